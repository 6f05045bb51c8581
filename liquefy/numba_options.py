"""Compilation options shared by every numba kernel.

cache: compiled code is stored in the user's cache folder (``~/.cache/liquefy/numba`` unless
NUMBA_CACHE_DIR is set: :mod:`liquefy.cache_folder`), so a second run, and the first after a
reinstall, compiles nothing.
error_model='numpy': a division by zero gives inf/nan instead of raising, which removes a branch
from every division in the hot loops (non-finite results are caught by the blow-up check).

No fastmath: every +, -, *, / and sqrt is rounded as IEEE 754 says, so a kernel gives the same bits
on every CPU and with every LLVM version, and "the same seed gives the same sample" holds across
machines. The flags used before ('contract', 'arcp', 'nsz') let LLVM fuse a * b + c into one FMA
instruction where the CPU has one (numba compiles for the CPU it runs on) and where its optimiser
chooses to, and replace x / y by x * (1 / y): each changes the last bit of a result, and a DEM run
is chaotic, so one bit in the random cloud (packing) or in a contact force grows into another
sample. tests/test_any_cpu.py compiles the packing kernels for a generic CPU (no FMA) and compares.
"""
KERNEL = dict(cache=True, error_model="numpy")
