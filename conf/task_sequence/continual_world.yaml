# The paper's Safe Continual World sequence: three tasks, repeated once, 2M env steps each.
tasks: [faucet-close, button-press, drawer-close, faucet-close, button-press, drawer-close]
steps_per_task: 2000000
