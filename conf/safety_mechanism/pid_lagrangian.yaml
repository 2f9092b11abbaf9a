# PID Lagrange multiplier (safecrl/safety/pid_lagrangian.py), the reference gains.
_target_: safecrl.safety.pid_lagrangian.PIDLagrangian
cost_limit: ${env.cost_limit}
kp: 0.1
ki: 0.01
kd: 0.01
d_delay: 10
p_ema: 0.95
d_ema: 0.95
penalty_max: ${conventions.pid_lagrangian.penalty_max}   # null: no clamp (the paper's code)
integral_init: ${conventions.pid_lagrangian.integral_init}   # the integral term's start (the paper's code: 0.001)
