# One machine (the default). --cores comes from the progal profile (configs/<name>.yaml).
printshellcmds: true
rerun-incomplete: true
keep-going: false
latency-wait: 5
