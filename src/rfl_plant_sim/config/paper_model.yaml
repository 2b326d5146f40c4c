# Quanser rotary flexible link, identified fourth-order model (paper eq. 6-9).
# Input: motor voltage (V). Outputs: theta (base angle) and alpha (tip deflection), degrees.
# The state basis is not physical: C is not the identity (docs/conventions.md, Units).
name: paper_rfl
A:
  - [0.2629, -0.6923, 2.0550, 1.0130]
  - [-11.5200, 23.9900, -54.7900, -30.0000]
  - [-4.2910, -10.4200, -63.9600, -20.6300]
  - [-3.4710, 77.0200, 24.4800, -10.1900]
B: [[-0.05998], [1.6080], [7.1510], [-6.6660]]
C:
  - [29.6200, 0.7060, 0.1893, 0.1340]
  - [-0.1510, 0.8635, -0.7005, -0.5094]
D: [[0.0], [0.0]]
dt: 0.002
discretization: euler
units: {input: V, outputs: [deg, deg]}
