#!/bin/sh
# ctest: systemd/trocard.service passes `systemd-analyze verify` and keeps the properties we
# rely on. Works as root without systemd as PID 1 (containers, CI): verify loads the unit
# offline. verify insists that ExecStart's binary exists, so it runs on a copy whose ExecStart
# points at EXE (the build's trocard, or /bin/true while trocard is not built here).
# verify exits 0 even on unknown keys or bad values (it only warns), so any output fails.
#   usage: verify_unit.sh UNIT EXE WORKDIR
set -eu
unit=$1 exe=$2 work=$3
if ! command -v systemd-analyze >/dev/null 2>&1; then
  echo "SKIP: systemd-analyze is not installed (apt-get install systemd)"
  exit 77
fi
fail() { echo "FAIL: $*"; exit 1; }

rm -rf "$work" && mkdir -p "$work"
copy="$work/trocard.service"
sed "s|^ExecStart=/usr/local/bin/trocard |ExecStart=$exe |" "$unit" >"$copy"
grep -q "^ExecStart=$exe --config /etc/trocar/trocard.yaml\$" "$copy" ||
  fail "ExecStart is not '/usr/local/bin/trocard --config /etc/trocar/trocard.yaml'"

rc=0
out=$(SYSTEMD_LOG_COLOR=0 systemd-analyze verify --man=no "$copy" 2>&1) || rc=$?
[ "$rc" -eq 0 ] || { echo "$out"; fail "systemd-analyze verify exited $rc"; }
[ -z "$out" ] || { echo "$out"; fail "systemd-analyze verify warned"; }

# What the daemon and docs/daemon.md depend on.
need() { grep -qx "$1" "$unit" || fail "missing '$1'"; }
need 'Type=notify'
need 'ExecReload=/bin/kill -HUP $MAINPID'
need 'Restart=on-failure'
need 'User=trocar'
need 'ProtectSystem=strict'
need 'NoNewPrivileges=yes'
need 'DevicePolicy=closed'
need 'DeviceAllow=char-video4linux rw'
need 'LimitMEMLOCK=infinity'
need 'CapabilityBoundingSet=CAP_SYS_NICE CAP_IPC_LOCK'
need 'AmbientCapabilities=CAP_SYS_NICE CAP_IPC_LOCK'
grep -Eq '^RestartPreventExitStatus=.*\b78\b' "$unit" || fail "a bad config (78) would restart-loop"
grep -Eq '^WatchdogSec=[1-9]' "$unit" || fail "no WatchdogSec="
grep -Eq '^LimitRTPRIO=[1-9]' "$unit" || fail "no LimitRTPRIO="
grep -q '^RestrictRealtime=' "$unit" && fail "RestrictRealtime= forbids SCHED_FIFO"
grep -q '^DynamicUser=' "$unit" && fail "DynamicUser= implies RemoveIPC= (pose segment)"
# Publish-only on loopback (docs/daemon.md: a drop-in allows the AR display's subnet).
need 'IPAddressDeny=any'
need 'IPAddressAllow=localhost'
need 'MemoryDenyWriteExecute=yes'
# The pose segment's directory, which no other user can write (the shipped configuration
# publishes there: docs/shared-memory.md).
need 'RuntimeDirectory=trocar'
need 'RuntimeDirectoryMode=0755'
shipped=$(dirname "$unit")/../config/trocard.yaml
grep -Eq '^    name: /run/trocar/poses( |$)' "$shipped" ||
  fail "$shipped does not publish in the unit's RuntimeDirectory (/run/trocar/poses)"
# The MetaMotion boards' additions stay.
need 'Wants=bluetooth.service'
need 'SupplementaryGroups=video dialout'
need 'DeviceAllow=char-ttyACM rw'
# The exposure score, offline, must not regress (2.0 before issue 12, 1.9 with its additions).
if score=$(SYSTEMD_LOG_COLOR=0 systemd-analyze security --offline=true --no-pager "$copy" 2>/dev/null |
  sed -n 's/.*Overall exposure level for [^:]*: *\([0-9.]*\).*/\1/p'); [ -n "$score" ]; then
  awk -v s="$score" 'BEGIN { exit !(s <= 1.9) }' || fail "systemd-analyze security: $score > 1.9"
  echo "exposure: $score"
fi
echo "ok: $unit verified (ExecStart stand-in: $exe)"
