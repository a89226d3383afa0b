"""seq2seq-serve-config: the settings of LeRobot's policy server for a Seq2Seq checkpoint.

    seq2seq-serve-config outputs/run/checkpoints/last/pretrained_model --env door_open -o serve.json
    lerobot-policy-server --config_path=serve.json          # on 127.0.0.1:7447 unless --host / --port

The file names the checkpoint, the task's observation and action features (as LeRobot's sim robot declares
them), the action rate and the endpoint (lerobot_seq2seq/serving.py); lerobot-policy-server's own options
override it on its command line (e.g. --model.device=cuda). A client: lerobot_seq2seq.serving.RemotePolicy.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def parse(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="seq2seq-serve-config", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("checkpoint", type=Path, help="a LeRobot checkpoint folder (.../pretrained_model)")
    ap.add_argument("--env", required=True, help="the task the checkpoint was trained on, e.g. door_open")
    ap.add_argument(
        "--host", default=None, help="the address to listen on (default: 127.0.0.1, loopback only)"
    )
    ap.add_argument("--port", type=int, default=None, help="the TCP port (default: 7447)")
    ap.add_argument("--device", default="cpu", help="torch device of the policy (default: %(default)s)")
    ap.add_argument("--deployment", default=None, help="the deployment's name (default: seq2seq-<env>)")
    ap.add_argument("-o", "--output", type=Path, required=True, help="the JSON file to write")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    from lerobot_seq2seq.serving import server_config, write_server_config

    try:
        given = {k: v for k, v in {"host": args.host, "port": args.port}.items() if v is not None}
        cfg = server_config(
            args.checkpoint, args.env, device=args.device, deployment=args.deployment, **given
        )
    except ValueError as e:
        print(f"seq2seq-serve-config: {e}", file=sys.stderr)
        return 1
    out = write_server_config(cfg, args.output)
    print(f"wrote {out}; serve it with:\n  lerobot-policy-server --config_path={out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
