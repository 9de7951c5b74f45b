# The paper's task on the square peg: no protective stop (safety.enabled: false), so a policy may land at
# any force. Every table made before the stop existed (2026-12-17) was measured so; this scenario
# reproduces them. Every other key keeps its default (vt_drake/scenario.py).
peg:
  shape: square
safety:
  enabled: false
