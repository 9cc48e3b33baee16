# A hand-made, feasible (0 <= u <= 1) excitation at 2 Hz for smoke runs; not optimal.
# Paper form per muscle: [A0, A1..A7, B1..B7], u(t) = A0/2 + sum_n A_n cos(2 pi n f t + B_n).
frequency: 2.0
amplitude: 0.31
flexor: [0.02, 0.005, 0, 0, 0, 0, 0, 0, 0.0, 0, 0, 0, 0, 0, 0]
extensor: [0.12, 0.05, 0, 0, 0, 0, 0, 0, -1.2, 0, 0, 0, 0, 0, 0]
