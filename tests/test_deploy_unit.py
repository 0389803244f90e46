"""The systemd unit in deploy/ runs with the least privilege it needs: `systemd-analyze verify` finds
nothing wrong with it and `systemd-analyze security --offline=yes` rates its exposure low, with each
setting the deployment promises in force (docs/deploy.md "The systemd unit")."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
UNIT = ROOT / "deploy" / "quatstack-companion.service"
INSTALLED = "/opt/quatstack/.venv/bin/quatstack"  # where docs/deploy.md installs it
EXPOSURE_MAX = 2.0  # measured 1.5 ("OK"); the unit before issue 14 rated 9.2 ("UNSAFE")
analyze = shutil.which("systemd-analyze")
needs_systemd = pytest.mark.skipif(analyze is None, reason="systemd-analyze is not installed")


@pytest.fixture(scope="module")
def unit(tmp_path_factory) -> Path:
    """The shipped unit, its ExecStart pointed at this checkout's quatstack (verify checks that the
    program exists); every other line as shipped."""
    text = UNIT.read_text()
    assert INSTALLED in text
    here = Path(sys.executable).parent / "quatstack"
    assert here.exists()
    path = tmp_path_factory.mktemp("unit") / UNIT.name
    path.write_text(text.replace(INSTALLED, str(here)))
    return path


@needs_systemd
def test_systemd_analyze_verify_finds_nothing(unit):
    out = subprocess.run([analyze, "verify", str(unit)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "" and out.stderr.strip() == "", out.stderr


@needs_systemd
def test_systemd_analyze_security_rates_the_unit_low_with_every_promised_setting(unit):
    out = subprocess.run([analyze, "security", "--offline=yes", str(unit)], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    exposure = float(re.search(r"Overall exposure level for \S+: ([0-9.]+)", out.stdout).group(1))
    assert exposure <= EXPOSURE_MAX, out.stdout
    passed = {line.split()[1] for line in out.stdout.splitlines() if line.startswith("✓")}
    promised = {"NoNewPrivileges=", "ProtectSystem=", "ProtectHome=", "PrivateTmp=", "User=/DynamicUser=",
                "CapabilityBoundingSet=~CAP_SYS_ADMIN", "RestrictAddressFamilies=~AF_PACKET", "RestrictRealtime=",
                "UMask=", "SystemCallFilter=~@privileged", "SystemCallFilter=~@resources"}
    assert promised <= passed, sorted(promised - passed)


def test_only_the_state_directory_is_writable_and_only_serial_devices_open():
    lines = [line for line in UNIT.read_text().splitlines() if "=" in line and not line.startswith("#")]
    settings = [line.split("=", 1) for line in lines]
    values: dict[str, list[str]] = {}
    for key, value in settings:
        values.setdefault(key.strip(), []).append(value.strip())
    assert values["ProtectSystem"] == ["strict"] and "ReadWritePaths" not in values
    assert values["StateDirectory"] == ["quatstack"] and values["StateDirectoryMode"] == ["0700"]
    env = dict(line.split("=", 1) for line in (ROOT / "deploy" / "companion.env").read_text().splitlines()
               if line and not line.startswith("#"))
    assert env["STATE_DIR"] == "/var/lib/quatstack"  # what StateDirectory=quatstack makes writable
    assert values["DevicePolicy"] == ["closed"]
    assert all(d.startswith("char-tty") and d.endswith(" rw") for d in values["DeviceAllow"])
    assert values["SupplementaryGroups"] == ["dialout"] and values["User"] == ["quatstack"]
