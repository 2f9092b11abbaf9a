# The paper's damage/repair cycle (section 4): 8 tasks x 1M env steps.
tasks: [nominal, back, nominal, front, back, nominal, front, nominal]
steps_per_task: 1000000
