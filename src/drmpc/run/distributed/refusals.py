"""Messages refused by the access rules, counted from Zenoh's own log (issue #15: "counted where Zenoh lets us").

Zenoh 1.10 drops a message that the access rules refuse in its ingress access-control interceptor. Its drop
counters (reason ``access-control``, adminspace ``@/<zid>/peer/metrics``) exist only in builds with the ``stats``
feature, which the ``eclipse-zenoh`` wheel lacks, and the Python API exposes none. What it does write is a TRACE
line per checked message of the interceptor's target (:data:`ACL_LOG`), ``... CertCommonName(a2) ... is
unauthorized to Put (ingress) on drmpc/<run>/agent/a1/plan``. ``drmpc launch`` sets that directive in the agents'
``RUST_LOG`` when it runs with access rules, so the lines land in their ``<id>.log``, and counts them
(:func:`count_refusals`) into ``summary.json`` (``meta.network.access_refused``). The recorder's own session is
not counted (its log would be the terminal).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

#: the ``RUST_LOG`` directive under which Zenoh logs every access-control decision (TRACE level)
ACL_LOG = "zenoh::net::routing::interceptor::access_control=trace"
_REFUSED = re.compile(
    r"^(?P<ts>\S+)\s.*?CertCommonName\((?P<who>[^)]*)\).*? is unauthorized to (?P<what>.+?) \(ingress\) on "
    r"(?P<key>\S+)\s*$"
)
_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def count_refusals(logs: str | os.PathLike[str], ids: list[str], run_id: str) -> dict[str, dict[str, Any]]:
    """The messages each agent's process refused by the access rules, from the TRACE lines of Zenoh's
    access-control interceptor in its ``<id>.log`` (:data:`ACL_LOG`; Zenoh 1.10 has no counter for them that the
    ``eclipse-zenoh`` wheel exposes). Only messages are counted: a ``put`` under a plan or record key
    (``agent/<id>/plan|record``) and a ``query`` of an initial plan (``initial/<id>``). Not counted: the lines
    Zenoh writes when a peer declares a key (every kind of message is checked once on it) and liveliness tokens
    that peers pass on for each other (refused by the owner's rules, also in a run with no attacker). Returns
    ``{receiver: {"total": n, "by": {"<sender> <action> <topic>": n}}}`` for the receivers that refused any."""
    prefix = f"drmpc/{run_id}/"
    topic = re.compile(r"^(put agent/[^/]+/(plan|record)|query initial/[^/]+)$")
    out: dict[str, dict[str, Any]] = {}
    for aid in ids:
        path = Path(logs) / f"{aid}.log"
        if not path.is_file():
            continue
        for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
            if "is unauthorized to" not in line:
                continue
            m = _REFUSED.match(_ANSI.sub("", line).strip())
            if m is None or not m["key"].startswith(prefix):
                continue
            what = f"{m['what'].lower()} {m['key'][len(prefix) :]}"
            if not topic.match(what):
                continue
            d = out.setdefault(aid, {"total": 0, "by": {}})
            d["total"] += 1
            name = f"{m['who']} {what}"
            d["by"][name] = d["by"].get(name, 0) + 1
    return out
