name: coupled-oscillators
description: Two masses joined by a spring-damper, split into two slaves (the master's test case).
# Mass 1 (state x1, v1) feels the coupling force F = k (x2 - x1) + c (v2 - v1) from mass 2
# and the reaction -F. Each slave is a linear system; the exact solution is expm(A t) x0.
slaves:
  mass1:
    type: linear_system
    parameters:
      # state [x1, v1], input [x2, v2] of the other mass; m1 = 1 kg, k = 10 N/m, c = 0.2 N s/m
      A: [[0, 1], [-10, -0.2]]
      B: [[0, 0], [10, 0.2]]
      C: [[1, 0], [0, 1]]
      D: [[0, 0], [0, 0]]
      x0: [1.0, 0.0]
      substeps: 10
  mass2:
    type: linear_system
    parameters:
      # m2 = 2 kg, same spring-damper
      A: [[0, 1], [-5, -0.1]]
      B: [[0, 0], [5, 0.1]]
      C: [[1, 0], [0, 1]]
      D: [[0, 0], [0, 0]]
      x0: [0.0, 0.0]
      substeps: 10
connections:
  - mass1.y -> mass2.u
  - mass2.y -> mass1.u
master:
  algorithm: gauss-seidel
  step: 0.01
  stop_time: 10.0
  extrapolation: 1
record:
  signals: [mass1.y, mass2.y]
  interval: 0.01
metrics:
  x1_final: {signal: mass1.y, index: 0, reduce: final}
  x2_final: {signal: mass2.y, index: 0, reduce: final}
plots:
  - title: Coupled oscillators, split across two slaves
    signals: [mass1.y, mass2.y]
    file: positions.png
