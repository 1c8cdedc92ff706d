#!/usr/bin/env bash
# Issue 17's long training runs: the `edge` model (m4 with a 256-wide decoder) on all four
# train parts at stride 1, one thread under nice, resumable across sessions. Start (or
# resume) the current one at the beginning of every session:
#     nohup bash train/run_edge.sh RUN SEED >> train/checkpoints/RUN-sSEED/progress.out 2>&1 &
# RUN (the runs so far, each with what it showed):
#   edge    16 epochs, Adam, the m4 loss. Best at epoch 2 (val ASCENT 0.4166/0.7497), then
#           overfit; stopped at epoch 7. checkpoints/edge-s0.
#   edge-r  5 epochs, AdamW 0.02 and 15 m of noise on the observed track. Worse than `edge`
#           at every epoch (0.4585/0.8298 after epoch 1 against 0.4362/0.7896); stopped in
#           epoch 2. checkpoints/edge-r-s0.
#   edge-a  3 epochs (annealed by the epoch `edge` peaked at), AdamW 0.01, the loss moved
#           toward ASCENT's reading: each agent's own best mode weighs 1, the window-joint
#           best 0.5, and a sample's error is ADE + 1.0 FDE (the FDE gap is the larger).
#   edge-h  edge-a plus half of the training windows turned half a turn about the runway
#           midpoint (--rotate-p 0.5: runway 26 traffic becomes runway 08 traffic, left
#           traffic both ways), against the overfitting `edge` showed: twice the scenes.
#           Seed 0: validation 0.4667/0.8240, 0.4168/0.7375, 0.4029/0.7080 after epochs 0-2,
#           against edge-a seed 0's 0.4689/0.8312, 0.4114/0.7253, 0.4061/0.7126: 0.7 % better
#           in ADE + FDE, inside edge-a's seed spread (1.1072-1.1187).
#   edge-h5 edge-h annealed over 5 epochs instead of 3: with the augmentation against
#           overfitting, does a longer schedule pay? Seed 0: yes, validation 0.3926/0.6971
#           (ADE + FDE 1.0897 against edge-a seed 2's 1.1072). Seeds 1, 2: 1.0879, 1.0923.
#   edge-h8 edge-h5 over 8 epochs: 3 -> 5 epochs gained 1.5 % on validation; does 8? No:
#           seed 0's best, epoch 6, 0.4000/0.7116 (ADE + FDE 1.1116), against edge-h5 seed 0's
#           1.0897 (epochs 0-7: 0.4789/0.8610, 0.4623/0.8176, 0.4218/0.7535, 0.4183/0.7345,
#           0.4075/0.7190, 0.4037/0.7222, 0.4000/0.7116, 0.4005/0.7130).
#   edge-w5 edge-h5's schedule and loss on the wider `edge-w` (1.7x the parameters, inside
#           the STM32F405's flash): is the model the limit? A little: seed 0 validation
#           0.3912/0.6906 (ADE + FDE 1.0818, edge-h5's best seed 1.0879); int8 on test better
#           than edge-a-q2 on 11 of 12 figures (7days3's ASCENT FDE 0.720 against 0.718).
#           Seed 1: validation 0.3889/0.6861 (1.0750), better on 7days1-2, worse on all of
#           7days3 (ASCENT FDE 0.736). Seed 2: 0.3935/0.7002 (1.0937), best of the three on
#           7days1-2, worse on all of 7days3: not the default (README, the spread).
#   edge-w5e edge-w5 with an exponential moving average of the weights (--ema-decay 0.999,
#           about a quarter epoch) validated, selected and exported: the same seed's data
#           order and draws as edge-w5, so seed 0 against edge-w5 seed 0 is the average's
#           effect alone (up to epoch 2 step 2000: session 11 resumed it with the packed
#           agents, whose dropout draws differ).
#   edge-wp5e edge-w5e on `edge-wp`: 10 modes and a mode-probability head (cross-entropy
#           against each agent's best mode, --mode-weight 0.1); each agent's 5 most probable
#           modes are its futures. An ensemble's pooled 30 futures held a far better best
#           (0.29/0.44 km) than any 5 picked without probabilities: does one model with
#           more hypotheses and a head that ranks them gain? No int8 format yet (export
#           refuses it); compared in float on validation first. Seed 0, stopped after
#           epoch 1 (session 11): validation 0.4944/0.8973, 0.4662/0.8686, far behind
#           edge-w5e's 0.4388/0.7748, 0.4033/0.7147; yet the best of all 10 modes was
#           0.3349/0.5440 (every 8th validation window): the modes are there, the head is not
#           (its top 5 held the best of 10 for 61 % of the agents, 50 % by chance; mean top
#           probability 0.145).
#   edge-wp5e1 edge-wp5e with the head's cross-entropy weighted 1.0 instead of 0.1. Stopped
#           in epoch 1 (session 11): validation 0.4819/0.8909 after epoch 0, the head's top 5
#           held the best of 10 for 62 % (mean top probability 0.147): the weight was not it.
#   edge-wd5e edge-wp5e1 on `edge-wd`: each mode scored from its own decoder output (the
#           features its trajectory is made of) instead of from the agent's condition.
#           Stopped in epoch 1 (session 11): validation 0.5095/0.9570 after epoch 0; the
#           head's top 5 held the best of 10 for 63 % (mean top probability 0.150), the best
#           of all 10 modes 0.3633/0.5890 (`python -m trajair_train.modes_report`). Three
#           heads, all near chance: the best-mode target itself may be the problem (modes
#           that are near ties make it noise); a soft target is the next thing to try.
#   edge-ws5e edge-wd5e with a soft target for the head: softmax(-error / 0.1 km) over the
#           10 modes (--mode-temperature-km 0.1) instead of the best mode alone, so near-ties
#           share the probability. Does the head then pick? No: stopped in epoch 2 (session
#           12): validation 0.5133/0.9559, 0.4717/0.8774 after epochs 0-1; after epoch 1 the
#           head's top 5 held the best of 10 for 64 % (63 % with the hard target), mean top
#           probability 0.150; its top 5 0.4705/0.8725, worse than modes 0-4 (0.4446/0.8031),
#           the best of all 10 0.3322/0.5339. Picking by the head with non-maximum
#           suppression of endpoints within 1 km: 0.4229/0.7626, still behind edge-w5e's
#           0.4033/0.7147 after epoch 1. Which of 10 hypotheses comes true is not predictable
#           from the 11 s of history; the 10 modes' advantage is coverage, which best-of-5
#           training of 5 modes already optimises.
#   edge-wj5e edge-w5e with the window-joint best mode weighted 0.2 instead of 0.5: the loss
#           nearer ASCENT's per-agent reading, at some cost to the paper's window-joint one.
#           Seed 0 (session 12): validation 0.4372/0.7785, 0.4001/0.7115, 0.3883/0.6888,
#           0.3842/0.6795, 0.3842/0.6797 (best epoch 3, ADE + FDE 1.0637: inside edge-w5e's
#           seeds, 1.0596-1.0762); int8 test, paper / ASCENT: 7days1 0.423/0.837 /
#           0.360/0.641, 7days2 0.435/0.856 / 0.403/0.720, 7days3 0.449/0.866 / 0.407/0.702:
#           worse than the default in the paper's reading everywhere, in ASCENT's better on
#           7days3 only. Seed 1: validation 0.4272/0.7542, 0.3928/0.6958, 0.3826/0.6742,
#           0.3809/0.6711, 0.3818/0.6729 (best epoch 3, ADE + FDE 1.0520, the best of any
#           run); int8 validation 0.3815/0.6725; test 7days1 0.416/0.821 / 0.354/0.625,
#           7days2 0.425/0.828 / 0.392/0.695, 7days3 0.447/0.868 / 0.410/0.713: better than
#           the default on 9 of 12 figures, worse on 7days3's paper ADE and FDE and ASCENT
#           FDE. Seed 2 (sessions 12-13): validation 0.4329/0.7630, 0.3961/0.7033, 0.3864/0.6835,
#           0.3847/0.6796, 0.3850/0.6815 (best epoch 3, ADE + FDE 1.0643).
#           Int8 test, paper / ASCENT: 7days1 0.424/0.834 / 0.360/0.634, 7days2 0.430/0.841 /
#           0.400/0.708, 7days3 0.453/0.875 / 0.418/0.723. The three seeds' means against
#           edge-w5e's: the paper's reading equal or worse on every split, ASCENT's equal on
#           7days1, worse on 7days2, better on 7days3 only: the validation gain (ADE + FDE
#           1.0520-1.0643 against 1.0596-1.0762) did not carry to test; edge-w5e stays.
#   edge-wf5e edge-w5e with the final point weighted 2.0 instead of 1.0 (--fde-weight 2.0):
#           ASCENT's FDE gap (9-25 %) is larger than its ADE gap (3-18 %); does a loss that
#           leans further toward the endpoint move it? Seed 0 (session 13): validation
#           0.4450/0.7588, 0.4102/0.7057, 0.3961/0.6852, 0.3912/0.6797, 0.3916/0.6819 (best
#           epoch 3, ADE + FDE 1.0708, edge-w5e seed 0 1.0732; the paper's reading 0.4749/0.9205
#           against 0.4765/0.9345); int8 validation 0.3920/0.6806; int8 test, paper / ASCENT:
#           7days1 0.423/0.821 / 0.366/0.634, 7days2 0.435/0.839 / 0.407/0.713, 7days3
#           0.453/0.855 / 0.418/0.712: against edge-w5e seed 0 every ADE worse (1-2.5 %), the
#           FDEs equal but 7days2's paper FDE (0.839 against 0.850): the weight moves error
#           from the endpoint to the path, not off it. Seed 1: validation 0.4422/0.7574,
#           0.4065/0.7080, 0.3971/0.6909, 0.3961/0.6904, 0.3962/0.6911 (best epoch 3, ADE + FDE
#           1.0865 against edge-w5e seed 1's 1.0750); int8 test 7days1 0.419/0.815 /
#           0.365/0.632, 7days2 0.435/0.841 / 0.405/0.705, 7days3 0.457/0.867 / 0.423/0.718:
#           every ADE worse than edge-w5e seed 1's again; the line is dropped.
#   edge-wb5e edge-w5e on `edge-wb`: the TCN's last block 24 channels wide instead of 16, so
#           the GAT and the decoder see 24 x 11 numbers of each agent's history instead of
#           16 x 11 (741,796 parameters, 1.21x). Is that summary the bottleneck? Float validation first (the core's
#           capacities would have to grow for it). Seed 0 (session 13): validation
#           0.4242/0.7568, 0.3929/0.6972, 0.3847/0.6814, 0.3877/0.6844, 0.3919/0.6919 (best
#           epoch 2, ADE + FDE 1.0661, inside edge-w5e's seeds; the best epoch 0-2 of any run,
#           then it overfits); int8 validation 0.3852/0.6822; int8 test, paper / ASCENT:
#           7days1 0.419/0.826 / 0.361/0.641, 7days2 0.433/0.853 / 0.403/0.721, 7days3
#           0.442/0.851 / 0.404/0.701: against edge-w5e seed 0 a little worse on 7days1-2,
#           better on 7days3 (ASCENT 0.404/0.701 against 0.410/0.712). Seed 1: validation
#           0.4286/0.7578, 0.3953/0.7066, 0.3846/0.6825, 0.3840/0.6794, 0.3864/0.6843 (best
#           epoch 3, 1.0634); int8 validation 0.3849/0.6807; int8 test 7days1 0.415/0.813 /
#           0.360/0.636, 7days2 0.433/0.848 / 0.406/0.723, 7days3 0.446/0.864 / 0.410/0.716:
#           worse than edge-w5e seed 1 on 11 of 12 figures. Two seeds, no gain: the summary
#           is not the bottleneck at this training. Seed 2 started (session 13) to finish the
#           three; stopping it is fair.
# It checkpoints every 10 minutes and on SIGTERM; `--resume` continues exactly (same data
# order, noise draws, dropout masks, learning rate and optimizer state; tests/test_fit.py).
# The runs live in train/checkpoints/ (tracked: a session's checkout starts from what was
# committed, so the checkpoint, its log and the progress lines are committed as they are
# reached; the checkpoint is written by tmp + rename, so a commit never catches half of
# one). The validation split is fixed (--val-seed 0) so seeds and runs are compared on the
# same scenes; the best epoch is chosen on it in ASCENT's reading.
set -euo pipefail
cd "$(dirname "$0")"
D=${TRAJAIR_DATA:-../../shared/data/trajair}
run=${1:?usage: run_edge.sh RUN SEED}
seed=${2:-0}
case "$run" in
edge) flags=(--epochs 16) ;;
edge-r) flags=(--epochs 5 --weight-decay 0.02 --obs-noise-m 15) ;;
edge-a) flags=(--epochs 3 --weight-decay 0.01 --joint-weight 0.5 --fde-weight 1.0) ;;
edge-h) flags=(--epochs 3 --weight-decay 0.01 --joint-weight 0.5 --fde-weight 1.0 --rotate-p 0.5) ;;
edge-h5) flags=(--epochs 5 --weight-decay 0.01 --joint-weight 0.5 --fde-weight 1.0 --rotate-p 0.5) ;;
edge-h8) flags=(--epochs 8 --weight-decay 0.01 --joint-weight 0.5 --fde-weight 1.0 --rotate-p 0.5) ;;
edge-w5) config=edge-w; flags=(--epochs 5 --weight-decay 0.01 --joint-weight 0.5 --fde-weight 1.0 --rotate-p 0.5) ;;
edge-w5e) config=edge-w; flags=(--epochs 5 --weight-decay 0.01 --joint-weight 0.5 --fde-weight 1.0 --rotate-p 0.5 --ema-decay 0.999) ;;
edge-wp5e) config=edge-wp; flags=(--epochs 5 --weight-decay 0.01 --joint-weight 0.5 --fde-weight 1.0 --rotate-p 0.5 --ema-decay 0.999 --mode-weight 0.1) ;;
edge-wp5e1) config=edge-wp; flags=(--epochs 5 --weight-decay 0.01 --joint-weight 0.5 --fde-weight 1.0 --rotate-p 0.5 --ema-decay 0.999 --mode-weight 1.0) ;;
edge-wd5e) config=edge-wd; flags=(--epochs 5 --weight-decay 0.01 --joint-weight 0.5 --fde-weight 1.0 --rotate-p 0.5 --ema-decay 0.999 --mode-weight 1.0) ;;
edge-ws5e) config=edge-wd; flags=(--epochs 5 --weight-decay 0.01 --joint-weight 0.5 --fde-weight 1.0 --rotate-p 0.5 --ema-decay 0.999 --mode-weight 1.0 --mode-temperature-km 0.1) ;;
edge-wj5e) config=edge-w; flags=(--epochs 5 --weight-decay 0.01 --joint-weight 0.2 --fde-weight 1.0 --rotate-p 0.5 --ema-decay 0.999) ;;
edge-wb5e) config=edge-wb; flags=(--epochs 5 --weight-decay 0.01 --joint-weight 0.5 --fde-weight 1.0 --rotate-p 0.5 --ema-decay 0.999) ;;
edge-wf5e) config=edge-w; flags=(--epochs 5 --weight-decay 0.01 --joint-weight 0.5 --fde-weight 2.0 --rotate-p 0.5 --ema-decay 0.999) ;;
*) echo "unknown run $run" >&2; exit 2 ;;
esac
out="checkpoints/$run-s$seed"
mkdir -p "$out"
export PYTHONPATH=.
exec nice -n 15 .venv/bin/python -m trajair_train fit --config "${config:-edge}" --threads 1 --seed "$seed" --val-seed 0 \
    --train "$D"/7days{1,2,3,4}/train --out "$out" --stride 1 --batch 64 "${flags[@]}" \
    --val-stride 4 --select ascent --checkpoint-minutes 10 --resume
