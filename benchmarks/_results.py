"""What every benchmark writes beside its table: machine facts and a JSON file in results/."""

import json
import os
import platform

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")


def machine_info() -> dict:
    """Core count, platform and the load average at the end of the run (speeds depend on it)."""
    return {"cpu_count": os.cpu_count(), "platform": platform.platform(), "load_avg_at_end": os.getloadavg()}


def write_result(name: str, payload: dict) -> str:
    """Write ``payload`` (with ``benchmark`` and ``machine`` first) to ``results/<name>.json``."""
    out = {"benchmark": name, "machine": machine_info(), **payload}
    os.makedirs(RESULTS, exist_ok=True)
    path = os.path.join(RESULTS, f"{name}.json")
    with open(path, "w") as fh:
        json.dump(out, fh, indent=2)
    print("wrote", path)
    return path
