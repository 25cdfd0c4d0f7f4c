"""Peak host memory of loading a run's policy, against restoring its whole training state (docs/play.md).

    python -m benchmarks.policy_memory RUN_DIR [--out FILE.json]

Each case runs in a fresh subprocess and reports `resource.getrusage(RUSAGE_SELF).ru_maxrss`:
`baseline` imports what loading needs and builds the environment (sizes only), `load_policy` also restores the
policy's leaves (orbax partial restore) and runs the policy once, `load_export` does so from `policy.msgpack`
(skipped where the run has none), `full_restore` restores the whole checkpoint as
resuming does (replay buffer included) through `Checkpointer.restore`.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

CASES = {
    "baseline": """
from mnse_jax.config.files import load_saved_config
from mnse_jax.policy.files import sizes
import mnse_jax.policy.network
sizes(load_saved_config(RUN))
""",
    "load_policy": """
import numpy as np
from mnse_jax import load_policy
policy = load_policy(RUN)
policy(np.zeros(policy.obs_size, np.float32)).block_until_ready()
""",
    "load_export": """
import numpy as np
from mnse_jax import load_policy
policy = load_policy(RUN / "policy.msgpack")
policy(np.zeros(policy.obs_size, np.float32)).block_until_ready()
""",
    "full_restore": """
import jax
from mnse_jax.runner.checkpoint import Checkpointer
from mnse_jax.config.files import load_saved_config
from mnse_jax.training import make_trainer
from mnse_jax.runner.sharding import Layout
config = load_saved_config(RUN)
trainer = make_trainer(config)
state = Checkpointer(RUN / "checkpoints").restore(None, Layout.of(config).abstract_state(trainer, config))
jax.block_until_ready(state)
""",
}
FOOTER = """
import resource
print("MAXRSS_KB", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def measure(run_dir: Path, case: str) -> float:
    """Peak resident memory (MiB) of one case in a fresh Python process."""
    code = f"from pathlib import Path\nRUN = Path({str(run_dir)!r})\n{CASES[case]}{FOOTER}"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    kb = int(next(line.split()[1] for line in out.splitlines() if line.startswith("MAXRSS_KB")))
    return kb / 1024


def main(argv: list[str] | None = None) -> int:
    from mnse_jax.runner.provenance import provenance

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    result = {"provenance": provenance(), "run_dir": str(args.run_dir), "peak_rss_mib": {}}
    for case in CASES:
        if case == "load_export" and not (args.run_dir / "policy.msgpack").is_file():
            continue
        result["peak_rss_mib"][case] = round(measure(args.run_dir, case), 1)
        print(f"{case}: {result['peak_rss_mib'][case]} MiB", flush=True)
    if args.out:
        args.out.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
