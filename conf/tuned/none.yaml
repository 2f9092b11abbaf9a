# @package _global_
# `tuned=none`: keep the presets' own numbers (the reference library's defaults).
