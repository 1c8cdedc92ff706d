#!/usr/bin/env bash
# Faults on the appliance's two lines (issue 16, stage 4), in one HIL run: the receiver
# firmware under QEMU reads an impaired Beast capture (garbage bursts, damaged and dropped
# frames: tests/captures/7days1-test-147-impaired.beast) replayed at 5x; its link goes
# through tests/hil/link_relay.py to `trajaird run --format mcu`, which injects noise both
# ways, stops reading the firmware for 15 s (QEMU then holds it: nothing lost), pauses the
# link for 10 s (HostMessage::Flow, a host that stops reading and says so, as RTS/CTS
# would), and resets the firmware mid-stream (QEMU monitor `system_reset`). Checks: the
# daemon's link decoder rejected and counted the damaged candidates and resynchronised
# (frames keep coming), the firmware counted the host's noise and its framer's resyncs,
# dropped the oldest frames while paused and counted them, the daemon saw the restart
# (an `mcu_restart` event, restarts = 1) and the firmware's predictions resumed after it.
set -euo pipefail
source "$(dirname "$0")/../hil/mcu_hil.sh"
capture="$root/tests/captures/7days1-test-147-impaired.beast"
qemu-system-arm -M netduinoplus2 -cpu cortex-m4 -nographic -icount shift=0 \
    -semihosting-config enable=on,target=native -serial pty \
    -chardev socket,id=link,path="$work/link.sock",server=on,wait=off -serial chardev:link \
    -monitor unix:"$work/mon",server,nowait -kernel "$elf" >"$work/qemu.log" 2>&1 &
qpid=$!
for _ in $(seq 100); do grep -q 'label serial0' "$work/qemu.log" && break; sleep 0.1; done
beast_pty=$(grep 'label serial0' "$work/qemu.log" | grep -o '/dev/pts/[0-9]*')
python3 "$root/tests/hil/link_relay.py" --link-sock "$work/link.sock" --monitor "$work/mon" \
    --pty-link "$work/link-tty" --noise-every 15000 --stall-at 250000 --stall-s 15 --pause-at 450000 --pause-s 10 --reset-at 900000 \
    >"$work/relay.log" 2>&1 &
rpid=$!
for _ in $(seq 100); do [ -e "$work/link-tty" ] && break; sleep 0.1; done
start_mcu_daemon "$work/link-tty"
"$bin" replay --capture "$capture" --to "$beast_pty" --speed 5
want=$("$bin" decode --format beast --summary-only "$capture" 2>/dev/null | python3 -c 'import json,sys; print(json.loads(sys.stdin.readline())["summary"]["frames_total"])')
sleep 8
# the relay must still be running: one that stopped by itself (an exception) is a failure,
# its log says why
relay_ok=1
kill -TERM "$rpid" 2>/dev/null || { relay_ok=0; echo "the relay stopped before the end"; }
wait "$rpid" || true; rpid=
kill -TERM "$dpid"; wait "$dpid" || true; dpid=
cat "$work/relay.log"
grep -E 'restarted|booted again' "$work/daemon.log" | sed 's/\x1b\[[0-9;]*m//g' | head -3
python3 - "$db" "$work/status.json" "$want" <<'PY'
import json, sqlite3, sys
db, status, want = sqlite3.connect(sys.argv[1]), json.load(open(sys.argv[2])), int(sys.argv[3])
q = lambda sql, *a: db.execute(sql, a).fetchone()[0]
frames = q("SELECT count(*) FROM raw_frames")
reset_t = q("SELECT min(time) FROM events WHERE kind = 'mcu_restart'")
restart_detail = q("SELECT detail FROM events WHERE kind = 'mcu_restart' LIMIT 1")
fw = q("SELECT count(*) FROM predictions WHERE model_id LIKE 'mcu:%'")
before = q("SELECT count(*) FROM predictions WHERE model_id LIKE 'mcu:%' AND t0 < ?", reset_t or 0)
after = q("SELECT count(*) FROM predictions WHERE model_id LIKE 'mcu:%' AND t0 > ?", (reset_t or 0) + 11)
mcu = status.get("mcu", {})
rej = mcu.get("link_rejected", {})
print(f"frames={frames} of {want} ({100 * frames / want:.1f} %) firmware_predictions={fw} (before the reset {before}, 11 s after it {after})")
print(f"restart at {reset_t}: {restart_detail}")
print(f"mcu={json.dumps(mcu)}")
checks = {
    "noise rejected and counted": sum(rej.values()) > 10 and rej.get("crc", 0) + rej.get("cobs", 0) > 0,
    # what is missing is what the pause dropped (counted by the firmware), what the noise
    # cut (counted by the daemon) and the frames read while the firmware rebooted
    "frames lost only to the counted drops, the noise and the reboot": 0.6 * want <= frames < want and want - frames <= mcu.get("firmware_link_dropped", 0) + sum(rej.values()) + 300,
    # counted by the firmware, summed by the daemon over the restart
    "the firmware dropped the oldest while paused, counted": mcu.get("firmware_link_dropped", 0) > 20,
    "one restart seen": mcu.get("restarts") == 1 and reset_t is not None and "resynchronised" in (restart_detail or ""),
    "predictions before and after the reset": before > 20 and after > 20,
    # one a second, counted since the firmware's reset (its counters restart with it)
    "the firmware counted the host's noise": mcu.get("firmware_host_frames_bad", 0) > 5,
    "the firmware's framer resynced on the impaired capture": mcu.get("firmware_garbage_bytes", 0) > 0,
}
for k, v in checks.items():
    print(f"{'ok  ' if v else 'FAIL'} {k}")
sys.exit(0 if all(checks.values()) else 1)
PY
[ "$relay_ok" = 1 ] || exit 1
echo "firmware faults HIL: ok"
