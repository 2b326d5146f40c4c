# Discrete LQR with reference feed-forward on (theta, alpha, theta_dot, alpha_dot).
# The state is reconstructed from the outputs and their rates: x = [C; C A]^-1 [y; ydot - C B u(k-1)].
# Weights act on the physical outputs: Q = M^T diag(q) M with M = [C; C A]; R = r.
name: lqr
model_file: null            # null: the shipped paper model
q_output: [30.0, 30.0, 0.01, 0.01]   # theta (1/deg^2), alpha (1/deg^2), theta_dot, alpha_dot ((s/deg)^2)
r_input: 1.0                # 1/V^2
