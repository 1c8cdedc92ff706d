#!/usr/bin/env bash
# HIL of the whole appliance (issue 16, stage 3): `trajaird replay` (5x) -> pty -> the
# receiver firmware under qemu-system-arm -M netduinoplus2 (USART1) -> its link (USART2) ->
# pty -> `trajaird run --format mcu` on a 5x clock. Checks in the database and the status:
# every raw frame of the capture recorded (as Beast frames) in order, the daemon's own
# fixes, the firmware's predictions stored under its model id with their seeds, the host's
# fallback (input.mcu_host_predict = "auto") silent while they come, no link frame rejected.
set -euo pipefail
source "$(dirname "$0")/../hil/mcu_hil.sh"
capture="$root/tests/captures/7days1-test-139.beast"
qemu-system-arm -M netduinoplus2 -cpu cortex-m4 -nographic -icount shift=0 \
    -semihosting-config enable=on,target=native -serial pty -serial pty -monitor none \
    -kernel "$elf" >"$work/qemu.log" 2>&1 &
qpid=$!
for _ in $(seq 100); do [ "$(grep -c 'char device redirected' "$work/qemu.log")" -ge 2 ] && break; sleep 0.1; done
beast_pty=$(grep 'label serial0' "$work/qemu.log" | grep -o '/dev/pts/[0-9]*')
link_pty=$(grep 'label serial1' "$work/qemu.log" | grep -o '/dev/pts/[0-9]*')
echo "firmware: Beast in on $beast_pty, link out on $link_pty"
start_mcu_daemon "$link_pty" 'mcu_host_predict = "auto"'
"$bin" replay --capture "$capture" --to "$beast_pty" --speed 5
want=$("$bin" decode --format beast --summary-only "$capture" 2>/dev/null | python3 -c 'import json,sys; print(json.loads(sys.stdin.readline())["summary"]["frames_total"])')
committed=0
for _ in $(seq 120); do
    committed=$(python3 -c "import json,sys; s=json.load(open(sys.argv[1])); print(s['store']['frames_committed'])" "$work/status.json" 2>/dev/null || echo 0)
    [ "$committed" -ge "$want" ] && break
    sleep 1
done
sleep 3
kill -TERM "$dpid"; wait "$dpid" || true; dpid=
python3 - "$db" "$work/status.json" "$want" <<'PY'
import json, sqlite3, sys
db, status, want = sqlite3.connect(sys.argv[1]), json.load(open(sys.argv[2])), int(sys.argv[3])
q = lambda sql: db.execute(sql).fetchone()[0]
frames = q("SELECT count(*) FROM raw_frames WHERE format = 0")
fixes = q("SELECT count(*) FROM fixes")
fw = q("SELECT count(*) FROM predictions WHERE model_id LIKE 'mcu:%'")
fw_seconds = q("SELECT count(DISTINCT t0) FROM predictions WHERE model_id LIKE 'mcu:%'")
host = q("SELECT count(*) FROM predictions WHERE model_id NOT LIKE 'mcu:%'")
ids = [r[0] for r in db.execute("SELECT DISTINCT model_id FROM predictions WHERE model_id LIKE 'mcu:%'")]
seeds_ok = q("SELECT count(*) FROM predictions WHERE model_id LIKE 'mcu:%' AND samples = 5 AND seed = t0 - (SELECT min(t0) FROM predictions WHERE model_id LIKE 'mcu:%') + (SELECT min(seed) FROM predictions WHERE model_id LIKE 'mcu:%')")
distinct = q("SELECT count(DISTINCT printf('%d/%d', t0, address)) FROM predictions WHERE model_id LIKE 'mcu:%'")
mcu = status.get("mcu", {})
print(f"frames={frames} of {want} fixes={fixes} firmware_predictions={fw} in {fw_seconds} s (seed = t0 + offset: {seeds_ok}, distinct: {distinct}) host_predictions={host} model_ids={ids} mcu={json.dumps(mcu)}")
# seeds: the firmware's seed + t0 (its base seed 0), consecutive with host t0 (one offset)
ok = frames == want and fixes > 500 and fw > 400 and fw == seeds_ok == distinct and host <= 8 and mcu.get("link_frames", 0) > want
# the daemon's Hello at open got the firmware's Boot: predictions under its model's name
ok = ok and ids == ["mcu:models/edge-w5e-q2.tjq8"]
ok = ok and all(v == 0 for v in mcu.get("link_rejected", {}).values()) and mcu.get("restarts", 1) == 0
sys.exit(0 if ok else 1)
PY
echo "firmware -> daemon HIL: ok"
