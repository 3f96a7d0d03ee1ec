"""``wander certs``: a lab CA, a robot certificate and workstation
certificates for TLS (mutual) on the robot-lab link, made with openssl.

The common name of a workstation's certificate is its identity in the robot
router's access control (``zenoh.security.control`` / ``telemetry``).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

DAYS = 825


def _run(*args: str) -> None:
    r = subprocess.run(["openssl", *args], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"openssl {' '.join(args[:2])} failed: {r.stderr.strip()}")


def make_certs(out: Path, robot_hosts: list[str], workstations: list[str], robot_name: str = "robot") -> list[Path]:
    if shutil.which("openssl") is None:
        raise RuntimeError("openssl is not installed (apt-get install openssl)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # The CA's key signs new identities: it lives apart from everything that
    # is copied to the robot and the workstations (ca.pem and each host's pair).
    private = ca_private_dir(out)
    private.mkdir(mode=0o700, exist_ok=True)
    ca_key, ca = private / "ca.key", out / "ca.pem"
    if (out / "ca.key").exists() and not ca_key.exists():  # made by an older wander certs
        (out / "ca.key").rename(ca_key)
    if not ca.exists():
        _run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", str(ca_key), "-out", str(ca),
             "-days", str(DAYS), "-subj", "/CN=wander-lab-ca")
    made = [ca]
    for name, hosts in [(robot_name, robot_hosts)] + [(w, []) for w in workstations]:
        key, csr, pem, ext = (out / f"{name}.{s}" for s in ("key", "csr", "pem", "ext"))
        _run("req", "-newkey", "rsa:2048", "-nodes", "-keyout", str(key), "-out", str(csr), "-subj", f"/CN={name}")
        sans = ["DNS:localhost", "IP:127.0.0.1"] + [f"IP:{h}" if h.replace(".", "").isdigit() else f"DNS:{h}"
                                                    for h in hosts]
        ext.write_text(f"subjectAltName={','.join(dict.fromkeys(sans))}\nextendedKeyUsage=serverAuth,clientAuth\n")
        _run("x509", "-req", "-in", str(csr), "-CA", str(ca), "-CAkey", str(ca_key),
             "-CAserial", str(private / "ca.srl"), "-CAcreateserial",
             "-out", str(pem), "-days", str(DAYS), "-extfile", str(ext))
        csr.unlink()
        ext.unlink()
        key.chmod(0o600)
        made += [pem, key]
    ca_key.chmod(0o600)
    return made


def ca_private_dir(out: Path) -> Path:
    """Where the CA's key is kept: beside the handed-out folder, not in it."""
    out = Path(out).resolve()
    return out.parent / f"{out.name}-ca-private"
