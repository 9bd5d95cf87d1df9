"""What the Snakemake workflow builds: the profile schema and the table/figure registry."""
