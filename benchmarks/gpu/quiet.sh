# Sourced by the GPU call scripts: `quiet` drops Warp's start-up banner and kernel-cache lines
# (and Python's warnings) from a command's output, so that a call's output tail is its table.
quiet() { grep -v '^Warp\|^Module\|^   CUDA\|^   Devices\|^   Kernel cache\|^     "\|^     /\|Warning\|warn('; }
