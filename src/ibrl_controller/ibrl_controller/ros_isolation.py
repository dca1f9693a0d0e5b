"""Keep ROS 2 traffic on this machine and away from other runs (tests, a demo, a user's).

`isolate()` sets, for this process and the children it starts:
  FASTDDS_DEFAULT_PROFILES_FILE             fastdds_loopback.xml: every DDS socket bound to
                                            127.0.0.1, shared memory on (unless the user set
                                            a profile of their own)
  ROS_AUTOMATIC_DISCOVERY_RANGE             SYSTEM_DEFAULT: the profile decides (LOCALHOST
                                            limits where discovery looks, not the interfaces
                                            DDS listens on, and adds sockets on 0.0.0.0)
  ROS_DOMAIN_ID                             the exported one if set (the user's choice);
                                            else one no other process here holds (a lock file)
  ROS_LOG_DIR                               a temporary folder, unless set

IBRL_DDS_NETWORK=1 is the switch for multi-machine use: no profile, discovery range SUBNET.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

LOOPBACK_PROFILE = Path(__file__).with_name("fastdds_loopback.xml")
DOMAIN_RANGE = range(10, 100)  # ids picked when none is exported
VALID_DOMAINS = range(0, 102)  # valid ids on Linux with the default port mapping
_LOCK_DIR = Path(tempfile.gettempdir()) / "ibrl-ros-domains"
_held_locks: list = []  # lock files stay open (held) for the life of the process


def claim_domain_id() -> int:
    """A ROS_DOMAIN_ID that no other process on this machine holds."""
    _LOCK_DIR.mkdir(exist_ok=True)
    start = os.getpid() % len(DOMAIN_RANGE)
    for i in range(len(DOMAIN_RANGE)):
        domain = DOMAIN_RANGE[(start + i) % len(DOMAIN_RANGE)]
        f = open(_LOCK_DIR / f"{domain}.lock", "w")  # noqa: SIM115 - held until exit
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.close()
            continue
        _held_locks.append(f)
        return domain
    raise RuntimeError(f"no free ROS_DOMAIN_ID in {DOMAIN_RANGE}")


class DomainError(ValueError):
    """The exported ROS_DOMAIN_ID is not a usable domain id (the message names it)."""


def user_domain_id() -> int | None:
    """The exported ROS_DOMAIN_ID, or None when none is set; DomainError names a bad one."""
    text = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return None
    if not text.isdigit() or int(text) not in VALID_DOMAINS:
        raise DomainError(
            f"ROS_DOMAIN_ID={text!r}: must be an integer in {VALID_DOMAINS.start}-"
            f"{VALID_DOMAINS.stop - 1} (unset it to have a free one picked)"
        )
    return int(text)


def isolate(respect_user_domain: bool = True) -> int:
    """Set the isolation variables in os.environ (idempotent); returns the domain id: the
    exported ROS_DOMAIN_ID when ``respect_user_domain`` and one is set, else a free one."""
    if os.environ.get("IBRL_DDS_NETWORK") == "1":
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    else:
        os.environ.setdefault("FASTDDS_DEFAULT_PROFILES_FILE", str(LOOPBACK_PROFILE))
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    if "IBRL_CLAIMED_DOMAIN" not in os.environ:
        user = user_domain_id() if respect_user_domain else None
        domain = user if user is not None else claim_domain_id()
        os.environ["IBRL_CLAIMED_DOMAIN"] = str(domain)
        os.environ["ROS_DOMAIN_ID"] = str(domain)
    if not os.environ.get("ROS_LOG_DIR"):
        os.environ["ROS_LOG_DIR"] = tempfile.mkdtemp(prefix="ibrl-ros-log-")
    os.environ.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    return int(os.environ["IBRL_CLAIMED_DOMAIN"])
