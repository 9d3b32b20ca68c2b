"""`make bench`: runs every benchmark script in this folder, one after the other."""
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPTS = ["core_fddp.py", "multibody_nodes.py", "vs_crocoddyl.py", "centroidal.py", "constrained.py", "vs_mim_solvers.py"]

if __name__ == "__main__":
    failed = []
    for name in SCRIPTS:
        path = os.path.join(HERE, name)
        if not os.path.exists(path):
            continue
        print(f"\n## {name}\n", flush=True)
        if subprocess.call([sys.executable, path]) != 0:
            failed.append(name)
    if failed:
        sys.exit(f"benchmarks failed: {', '.join(failed)}")
