# The round peg at the default 2 mm clearance; every other key keeps its default
# (vt_drake/scenario.py).
peg:
  shape: round
