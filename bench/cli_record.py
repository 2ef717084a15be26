"""Record what a set of CLI commands print (``--json``), to compare two versions of sraf byte for byte.

    python bench/cli_record.py OUT.json            # run every command of COMMANDS with this checkout's sraf
    python bench/cli_record.py --compare A.json B.json

A refactor must leave every optimum, path and ``--json`` byte unchanged: record before, record
after, compare.  Timings (``stats``' seconds) are dropped before comparing; everything else must
match exactly.  Run from the root of a checkout (the commands read ``examples/``).
"""

from __future__ import annotations

import json
import subprocess
import sys

#: the recorded commands (``sraf`` is run as this interpreter's ``-m sraf.cli``)
COMMANDS = [
    "sraf plan --map examples/field.csv --json",
    "sraf plan --map examples/field.csv --formation wedge --robots 5 --rotation-step 45 --team tspr --path pmm "
    "--model continuous --start bottom --goal 0,10 --json",
    "sraf plan --map examples/field.csv --formation 0,0;1,0;1,1 --connectivity 4 --json",
    "sraf plan --map examples/field.csv --formation all --robots 4 --json",
    "sraf plan --map examples/field.png --json",
    "sraf plan --map examples/warehouse.yaml --formation line --robots 2 --json",
    "sraf plan examples/paper.toml --json",
    "sraf plan examples/gap.toml --model continuous --json",
    "sraf plan --map examples/field.csv --formation 0,0;0,2 --sensing-range 2 --json",
    "sraf plan examples/shield.toml --json",
    "sraf plan examples/shield.toml --shielding 0 --json",
    "sraf plan --map examples/field.csv --robots 3 --threat=-2,6,12,step,p_harm=0.3,los --vulnerability 1,2,1 --json",
    "sraf plan examples/corridor.toml --json",
    "sraf plan --map examples/field.csv --formation line --reshape column,wedge --reshape-cost 0.3 --connectivity 16 "
    "--json",
    "sraf plan examples/patrol.toml --json",
    "sraf plan examples/patrol.toml --horizon 14 --json",
    "sraf plan examples/warehouse.toml --json",
    "sraf plan --map examples/field.csv --path pmm --team tsvi --json",
    "sraf compare examples/gap.toml --team tspr,tsvi --model discrete,continuous --json",
    "sraf compare --map examples/field.csv --robots 3 --json",
    "sraf front examples/patrol.toml --json",
    "sraf front --map examples/field.csv --horizon 30 --json",
]


def _clean(x):
    """Drop what differs run to run: timings."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items() if not k.startswith("seconds")}
    if isinstance(x, list):
        return [_clean(v) for v in x]
    return x


def record(out_path: str) -> None:
    out = {}
    for cmd in COMMANDS:
        argv = [sys.executable, "-m", "sraf.cli", *cmd.split()[1:]]
        p = subprocess.run(argv, capture_output=True, text=True)
        try:
            body = _clean(json.loads(p.stdout)) if p.returncode == 0 else None
        except json.JSONDecodeError:
            body = p.stdout
        out[cmd] = {"rc": p.returncode, "json": body, "stderr": p.stderr.strip().splitlines()[-1:] if p.returncode else []}
        print(f"{p.returncode}  {cmd}", file=sys.stderr)
    with open(out_path, "w") as fh:
        json.dump(out, fh, indent=1, sort_keys=True)


def compare(a_path: str, b_path: str) -> int:
    a, b = json.load(open(a_path)), json.load(open(b_path))
    differ = 0
    for cmd in sorted(set(a) | set(b)):
        if a.get(cmd) != b.get(cmd):
            differ += 1
            print(f"DIFFERS: {cmd}")
            ja, jb = (a.get(cmd) or {}).get("json"), (b.get(cmd) or {}).get("json")
            if isinstance(ja, dict) and isinstance(jb, dict):
                keys = sorted(k for k in set(ja) | set(jb) if ja.get(k) != jb.get(k))
                print(f"   keys: {keys}")
    print(f"{len(set(a) | set(b)) - differ} of {len(set(a) | set(b))} commands identical")
    return 1 if differ else 0


if __name__ == "__main__":
    if sys.argv[1:2] == ["--compare"]:
        sys.exit(compare(sys.argv[2], sys.argv[3]))
    record(sys.argv[1])
