# @package prior
# No prior: likelihood only (plain IK), the baseline that shows what a prior buys.
name: none
