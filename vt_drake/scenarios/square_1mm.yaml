# The square peg with 1 mm of clearance (0.5 mm of play each side): the tighter of the two holes the
# force-limit issue evaluates at, and where its demonstration-cloned policies train (docs/policy.md).
peg:
  shape: square
  clearance: 0.001
