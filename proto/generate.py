"""Generate the Python gRPC code for amprl's wire protocol from ``proto/amprl/v1/*.proto``.

    python proto/generate.py            # writes amprl/v1/<name>_pb2.py, _pb2.pyi, _pb2_grpc.py
    python proto/generate.py --out DIR  # somewhere else (the staleness test compares the two)

Uses grpcio-tools' bundled protoc, so the result depends only on the pinned grpcio-tools version.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent


def generate(out: Path) -> list[Path]:
    from grpc_tools import protoc

    protos = sorted((HERE / "amprl" / "v1").glob("*.proto"))
    out.mkdir(parents=True, exist_ok=True)
    args = ["protoc", f"-I{HERE}", f"--python_out={out}", f"--pyi_out={out}", f"--grpc_python_out={out}",
            *[str(p.relative_to(HERE)) for p in protos]]
    if protoc.main(args) != 0:
        raise SystemExit("protoc failed")
    pkg = out / "amprl" / "v1"
    return sorted(p for p in pkg.iterdir() if p.suffix in (".py", ".pyi"))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=REPO, help="root to write amprl/v1/ under (default: the repository)")
    files = generate(ap.parse_args().out)
    for f in files:
        print(f"wrote {f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
