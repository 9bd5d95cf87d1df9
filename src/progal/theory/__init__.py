"""MI estimators and the checks of Prop. 1, Thm. 1 and Prop. 2 (paper section 4)."""
