# Campaign recipe (issue 13), round 3: frsnet_aa_fast warm-started from the bundled round-1 weights.
# Round 2 (1e-3, synthetic textures only, [8|24, 128] px) was unstable and its best snapshot traded
# KITTI for Middlebury, so round 3 keeps the full range [8, 128] but (a) halves the learning rate,
# (b) renders photographs (data.options.photos: auto = the cache of scripts/fetch_photos.py, falling
# back to skimage's) through the camera model (noise, blur, gain/gamma differences between the views),
# and (c) scores every 100 steps on 8 real pairs at 384 px (val_real) as a cheap trend; the snapshots
# are chosen with scripts/devval_score.py on all 30 pairs. Why 128 and not max_disparity (180): the
# hypotheses -D/2 ... D/2-1 give each scale a positive residual of at most (D/2 - 1) = 3 px, so the
# network's positive reach is 3 * (24+12+6+3) = 135 px, and soft-argmin never quite reaches its last
# candidate.
# From step 550 (session 3) the run goes on with seeded training (seeding.prob 0.5: half the batches
# start at scale 12 from a corrupted ground truth, as the second of two passes does) and scores its
# checkpoints with the shipped two-pass inference at full size: the two-pass devval figure of the
# snapshots swung between 45 and 74 % Middlebury bad-3 (steps 200-500) while one pass at 384 px
# improved steadily, i.e. the seeded pass, never trained, is the fragile part.
# Round 3 ended at step 900 and was bundled (devval two passes: Middlebury bad-3 36.4 %, KITTI D1
# 13.0 %, ETH3D 4.4 %; docs/model-card.md). Ready for round 4: warm start from it, a fresh seed and
# folder, seeded training and two-pass validation from the first step, and a long low-lr tail (the
# best snapshots of rounds 2-3 came right after the last decay).
# Round 4 (session 4, runs/campaign_r4) did exactly that and got worse on every family (end: 73.3 /
# 14.3 / 6.0 %; one pass lost every disparity beyond 32 px; synthetic val EPE 7.4 -> 10.3 px): half
# the batches seeded from step 0 at lr 5e-4 starve the coarsest head and the unseeded path that the
# first of the two passes is. Not bundled (docs/model-card.md). Round 5: warm start from the bundled
# round-3 file again, a fresh seed, seeding 0.2, lr 2.5e-4 halved at 600 and 850, so the recipe stays
# close to the one that produced the bundled weights (round 3's seeded tail at low lr).
# Round 5 (session 5, runs/campaign_r5, 1,000 steps) swung from snapshot to snapshot: devval two passes
# Middlebury bad-3 35.6 / 58.8 / 33.0 / 56.7 / 38.6 / 39.2 / 42.4 / 48.3 % at steps 200 / 400-1000,
# the large-disparity bins (64-128 px) carrying the swing; step 500 (constant lr 2.5e-4, before the
# decays) was best on all three families (33.0 / 11.9 / 3.8 %) and is bundled. Averaging the weights of
# steps 500-1000 or 700-1000 did not help (40.6 / 40.3 %). Round 6: the same recipe from step 500,
# constant lr, a fresh seed, and a snapshot every 50 steps to choose among. It did worse (step 477, max_seconds:
# devval 37.8-53.3 / 13.5-15.1 / 4.0-7.1 % over steps 300-477; val_real 43.6 % at step 50 against round 5
# step 500's 24.9 %): at 2.5e-4 the good snapshot loses its large disparities within 50 steps. Not bundled.
# Round 7 (session 6) from the bundled file at lr 1e-4, data.seed 7, in three legs: 7a mixed data with a
# weight EMA (train.ema 0.99), 7b the same with train.freeze_bn, 7c photo mode only (data.mode=photo) with
# freeze_bn + EMA. 7a/7b were worse at every snapshot (38-58 % Middlebury); 7c held and its step 350 is
# bundled (devval two passes 30.0 / 10.2 / 3.2 %; docs/model-card.md, session 6). The snapshot swing is
# mostly BatchNorm running statistics (swapping them between two round-5 snapshots moved most of the gap),
# hence freeze_bn. Round 8: round 7c's recipe from the new bundle, data.seed 8. Its first 250 steps (end of
# session 6, runs/campaign_r8) had val_real 42-48 % against the bundle's 24.0 %: try a lower lr (3e-5)
# or larger effective batches before long runs, and score every snapshot.
# Round 9 (session 7) found why every leg since round 3 lost the bundled file's real accuracy within
# 25-50 steps: the one-pass training pairs with disparities beyond 64 px. From the bundled file at lr 1e-4,
# photo mode, frozen BatchNorm, no seeding, 25 steps: data.max_disp [8, 128] -> val_real 52.3 %, [8, 64] ->
# 26.1 % (step 50: 24.2 %, the bundled file 24.0 %), synthetic val EPE 6.51 vs 6.22 px. Random weight
# perturbations of the same size leave val_real unchanged, so it is the direction of those gradients,
# not the step size (lr 3e-5 and 4x larger batches via train.accumulate also lost it). One pass cannot
# reach ~100+ px (each head adds at most 3 cells), so those pixels push every head towards its largest
# positive residual; two-pass inference handles large disparities with a half-size first pass anyway.
# Legs A and F (454 and 209 steps at [8, 64], no seeding) then held the bundled file's devval (best: A step
# 200, 29.3 / 10.5 / 3.3 % against 30.0 / 10.2 / 3.2 %) but did not beat it on both Middlebury and KITTI:
# not bundled. Round 10 (session 8) trained inference's two passes instead (seeding.source: two_pass,
# every batch: a half-size pass from zero supervised at half scale, its detached result seeding the
# full-size pass at scale 12), which lets the full 8-128 px range train without the one-pass bias:
# after 50 / 100 steps devval 26.1 / 24.1 % Middlebury, 9.6 / 9.7 % KITTI D1, 2.5 / 2.6 % ETH3D against
# the starting file's 30.0 / 10.2 / 3.2 % (docs/data.md ablation; docs/model-card.md, session 8).
# This file is now that recipe: data.max_disp [8, 128], seeding {prob: 1.0, source: two_pass}.
# Round 11 (session 9) ran it from the round-10 file with one change per leg: 288x576 crops at batch 2,
# mixed mode, 384x768 at batch 1, log-uniform per-pair ranges (data.options.max_disp_dist: log). None
# beat the bundle on every family (best: 288x576 step 100, 23.4 / 8.8 % Middlebury / KITTI but ETH3D
# 3.0 -> 4.5 %; docs/model-card.md, session 9): the recipe is on a plateau. A 150-step probe with the
# camera effects off (data.options.camera=none) was the one leg that kept ETH3D below the start (2.8 %;
# 24.0 / 9.05 %): run it longer next, then the refinement or the frsnet_aa model.
# Round 12 (session 10) ran camera-off legs with one more change each (288x576 batch 2; Huber beta 0.2,
# loss.beta; lr 3e-5; only the refinement, train.trainable): every single snapshot stayed within about
# a point of the start (23.0-24.0 % Middlebury, 9.1-9.8 % KITTI; refinement-only worse), but the plain
# mean of 8 snapshots of these legs (frozen BatchNorm: they share the start's statistics;
# scripts/average_weights.py) was better on 23 of 30 pairs and is bundled (22.8 / 8.99 / 3.9 %;
# docs/model-card.md, session 10). Next: the same recipe from the soup, several short legs with fresh
# seeds side by side, and a soup of their snapshots again.
# Round 14 (session 11) did that (data.seed 27-29, 200 / 200 / 150 steps, runs/r14_s27-29): every snapshot
# stayed in the band of the single snapshots (22.0-23.8 % Middlebury, 9.1-10.1 % KITTI, ETH3D worse), and
# their soups came back to the start's figures, no better (docs/model-card.md, session 11): not bundled.
# More seeds of this recipe will not move the soup; the next round needs a change to what the heads learn
# (their sub-pixel precision), not more samples of the same noise. A last probe did change it: the DEFAULT
# loss weights (coarse iCFR outputs 0.1 / their levels 0.05, frsnet/train/loss.py) instead of the 0.5 / 0.2
# every recipe carried since session 1 (to leave the constant-disparity plateau): step 100 (runs/r14_lw,
# data.seed 30) gave 22.3 / 8.76 / 3.1 % and Middlebury bad-1 41.9 % (soup 22.8 / 8.99 / 3.9 / 44.6 %) and
# is bundled. So this file now trains with the default weights. Round 15 (session 12, data.seed 31) ran it from
# that file as is (runs/campaign_r15), with supersampled photo pairs (data.options.supersample=2, runs/r15_ss)
# and with depth-edge loss weighting (loss.edge_weight=1.0, runs/r15_edge), ~200 steps each: single snapshots
# in the usual band; the mean of the start and the step-200 snapshots of the first two is bundled (22.2 / 8.63
# / 2.9 %; docs/model-card.md, session 12, which also shows the gap to SGBM sits within ~20 px of depth edges).
# Next: round 16 from it, data.seed 32; longer edge-weighted or supersampled legs, then a soup again.
# Round 16 (session 13, data.seed 32-34, data.options.supersample 2 in every leg) added guided up-sampling
# between the scales (model.overrides.upsample=guided, "train.lr_mult={upsamplers.: 10}"): the modules learn
# the oracle task but barely change the maps in the network (the coarse maps are already smooth at edges);
# the mean of three of its snapshots, up-samplers dropped, is bundled (21.6 / 8.36 / 3.4 %; docs/model-card.md,
# session 13). Round 17: data.seed 35; sharper coarse outputs are the lever (see the model card's "Next").
# Round 18 (session 14, data.seed 36-41): depth edges on photo edges (data.options.edge_contrast=0.015),
# photographed objects in front (data.options.objects=auto, scripts/fetch_objects.py), candidate propagation
# in the loop ("model.overrides.propagate=[6,3]") and lr 3e-5: every leg raised KITTI D1 within 50 steps,
# no soup improved Middlebury and KITTI together; not bundled. Propagation at inference alone gives the
# bundled file 21.2 / 8.5 / 3.2 % (frsnet predict --propagate). Next round: data.seed 43; the synthetic
# pairs, not the optimisation, are what limits (docs/model-card.md, session 14); leg s (seed 42, supersample 1) too.
# Round 19 (session 15, data.seed 43, runs/r19_a, 1,000 steps, plain) was scored with the new default edge
# propagation at inference (frsnet/models/edge_propagation.py: the bundle 20.45 / 7.92 / 2.88 %): every soup
# lowered KITTI D1 (7.5-7.7 %), ETH3D and bad-1, none Middlebury bad-3 (best 20.49 %): not bundled
# (docs/model-card.md, session 15); a second leg (data.seed 44, runs/r19_b, 202 steps) and soups across both
# legs did not either (20.6 / 7.7 %). Next round: data.seed 45, a longer leg.
# Round 20 (session 16, data.seed 45, runs/r20_a, 1,105 steps, plain) was scored with the default final
# steps (edge propagation, occlusion fill, guided median: the round-16 soup 17.48 / 7.49 / 2.46 %): step
# 1100 gave 17.00 / 6.67 / 2.15 % (KITTI D1 below SGBM's 7.02) and is bundled; steps 700 / 900 and three
# soups were worse on Middlebury (docs/model-card.md, session 16). Next round: data.seed 46, from it, as long.
# Round 21 (session 17, data.seed 46, runs/r21_a, 1,364 steps): the mean of the start and steps 1050, 1150,
# 1350 bundled (16.92 / 6.62 / 1.58 %). Round 22 (session 18, data.seed 47, runs/r22_a, 1,401 steps, lr 5e-5,
# scored with three passes and the local search): the mean of the start and steps 750, 1300 bundled
# (15.47 / 5.84 / 1.35 %, below SGBM on every family). Round 23 (session 19, data.seed 48, lr 5e-5,
# runs/r23_a, 1,404 steps): no snapshot or soup improved Middlebury and KITTI together (best: step 1400,
# 15.44 / 6.10 / 1.17 %), not bundled (docs/model-card.md, session 19). Next round: data.seed 49, lr 2.5e-5.
# Round 24 (session 20, seed 49, lr 2.5e-5, runs/r24_a, 1,286 steps): the last step bundled (15.38 / 5.77 /
# 1.33 %). Round 25 (session 21, seed 50, runs/r25_a, 1,214 steps): the last step bundled again (15.30 / 5.73 /
# 1.31 %); gains now sit within the snapshots' swing. Next round: data.seed 51, the same rate.
# Round 26 (session 22, seed 51, runs/r26_a, 961 steps): no snapshot or soup improved KITTI D1 (best 5.79 vs
# 5.73 %), not bundled; the same batches with loss.ce_weight=0.2 (runs/r26_ce) were worse at step 500
# (docs/model-card.md, session 22). Next round: data.seed 52 and a change to the recipe (train.accumulate=4,
# or lr 1e-5): this rate has converged.
# Round 27 (session 23, seed 52) ran both: runs/r27_a (train.accumulate=4, 297 steps) and runs/r27_b (lr 1e-5,
# 800 steps); every snapshot and soup raised KITTI D1 (5.74-5.90 vs 5.73 %), the best Middlebury 15.25 %: not
# bundled (docs/model-card.md, session 23). Next round: data.seed 53, and a change to the model or the data.
# Round 28 (session 24, seed 53): runs/r28_a ("data.size=[288,576]" train.batch_size=2, 748 steps) and runs/r28_b
# ("train.trainable=[heads,refinement]", 749 steps); every snapshot raised KITTI D1 again, but the mean of the
# round-25 file, 28a step 450 and 28b's last step is bundled (15.15 / 5.68 / 1.30 %; docs/model-card.md,
# session 24). Next round: data.seed 54, both legs again from the new file, longer, then a soup with it;
# channels_last from now on (1.06-1.19x pairs/s on the AMD CPU, docs/training.md).
# Round 29 (session 25, seed 54): both legs again from the round-28 file, longer (runs/r29_a 923 steps, runs/r29_b
# 1,426): every snapshot and soup raised KITTI D1 (5.76-5.91 vs 5.68 %; best Middlebury 14.99 %), not bundled
# (docs/model-card.md, session 25). Next round: data.seed 55, a driving-like scene type as the data change.
# Round 30 (session 26, seed 55): runs/r30_a (plain, 1,063 steps) and runs/r30_b (data.options.street=0.3: 30 % of the
# photo pairs street-like, docs/synthetic.md; 1,024 steps); no snapshot or soup beat the start on Middlebury or KITTI
# (best 15.17 / 5.72 %), not bundled; beside the plain leg the street pairs did no harm (Middlebury 15.30 vs 15.74 %,
# KITTI 5.75 vs 5.90 %; docs/model-card.md, session 26), so they stay. Next round: data.seed 56, wide low crops
# ("data.size=[144,576]") beside the plain config.
# Round 31 (session 27, seed 56): runs/r31_b (144x576 crops, 828 steps): Middlebury better (14.91 % at the last step)
# but KITTI D1 worse (5.98-6.14 %); runs/r31_d trained frsnet_aa from the exact transplant of the bundle
# (scripts/transplant_weights.py; 465 steps): KITTI up as always (best: step 200, 15.15 / 5.77 %). Not bundled; the transplant
# itself now ships as frsnet_aa (docs/model-card.md, session 27). Next round: data.seed 57; a mix of 192x384 and 144x576
# crops (not an option yet), or frsnet_aa with a larger rate on its hidden parts.
# Round 32 (session 28, seeds 57-58): runs/r32_c (camera={textureless: 0.3}, 1,118 steps) and runs/r32_d (the new
# data.crops: 192x384 and 144x576 mixed per batch, rendered at 192x576; 903 steps): every snapshot and soup within
# 0.2 of the start on Middlebury and 0.1-0.3 worse on KITTI (best: the start + d 800, 15.13 / 5.78 %), not bundled
# (docs/model-card.md, session 28). runs/r32_e (frsnet_aa from its transplant, seed 59, "train.lr_mult={'*offset_mask*': 10}",
# 201 steps): worse (step 200: 15.65 / 6.08 %). Next round: data.seed 60; a longer frsnet_aa leg at the plain rate
# beside a plain frsnet_aa_fast leg.
# Round 33 (session 29, seeds 60-61): runs/r33_a (frsnet_aa from its transplant at the plain rate, 400 steps: 15.25 /
# 5.91 %) and runs/r33_b (street: 0.7, 838 steps: 15.44-15.97 / 5.80-6.04 %); every file worse than the start on both,
# not bundled (docs/model-card.md, session 29). Eleven scored legs since round 29 have not moved Middlebury and KITTI
# together: the synthetic fine-tuning has converged here. Next round: data.seed 62; only a change of signal (real
# pairs without ground truth, a GPU's longer legs) is left to try.
# Round 34 (session 30, seeds 62-64, 288x576 crops at batch 2): runs/r34_a (two passes, 559 steps: 15.61 / 5.81 %)
# and, new, inference's three passes trained as such (seeding.source=multi_pass seeding.passes=3): runs/r34_b
# (557 steps, best step 300: 15.19 / 5.76 %) and runs/r34_c (300 steps: 15.80 / 5.81 %); soups with the start
# 15.19-15.23 / 5.73-5.76 %: not bundled (docs/model-card.md, session 30). Next round: data.seed 65.
# Round 35 (session 31, seed 65): runs/r35_a (three passes, only heads and refinement trainable, 192x384 batch 4,
# 1,601 steps): step 600 15.00 / 5.80 % (the best Middlebury since session 24, KITTI worse again), soups 15.14-15.48 /
# 5.76-5.84 %: not bundled (docs/model-card.md, session 31). Next round: data.seed 66.
# Round 36 (session 32, seeds 66-67): the first bf16 legs, scored beside fp32 on the same batches: runs/r36_a (bf16,
# seed 66, 1,264 steps) and runs/r36_b (fp32, the same seed and start, 610 steps): steps 400 / 600 15.34 / 15.50 %
# Middlebury, 5.84 / 5.92 % KITTI D1 in bf16 against 15.19 / 15.46 %, 5.94 / 5.83 % in fp32 — the same within the
# snapshots' swing either way, at 1.35x the steps per hour, so the campaign now trains in precision auto (bf16 where
# the CPU has bf16 arithmetic). No file beat the start on both (best: the start + 36a step 800, 15.08 / 5.81 %);
# runs/r36_c (bf16, seed 67) in docs/model-card.md, session 32. Next round: data.seed 68.
# Round 37 (session 33, seed 68): runs/r37_a (bf16, 2,000 steps): step 1650 15.28 / 5.67 %, soups up to KITTI 5.64 %
# but 15.21-15.39 % Middlebury: not bundled (docs/model-card.md, session 33); 37b (seed 69) lost unscored.
# Next round: data.seed 70.
# Round 38 (sessions 34-38; 34-37 cut off unscored; session 38 on an AVX2 host, fp32): runs/r38_a (seed 70, 948 steps:
# best 15.34 / 5.77 % at step 700) and runs/r38_b (seed 71, three passes, heads+refinement, 643 steps: 15.60 / 5.86 %);
# every snapshot and soup worse than the start (15.15 / 5.67 % on that host): not bundled (docs/model-card.md,
# sessions 34-38). Next round: data.seed 72, and a new signal rather than another seed.
# Round 39 (session 39, seeds 72-74) tried one: real pairs with ground truth mixed in (data.real, scripts/fetch_stereo.py:
# Middlebury 2006 Aloe and 2003 Cones): runs/r39_real (Aloe, 25 %, 498 steps), runs/r39_real2 (both, 25 %, top [52, 128],
# 780 steps: Middlebury 15.07 % at the last step, the best since round 35, but KITTI D1 6.01 %), runs/r39_real3 (both,
# 50 %, lr 1.25e-5, 458 steps), runs/r39_real4 (seed 75, both, 50 %, only heads + refinement, 433 steps: 15.07 / 5.79 %);
# every file and soup worse than the start on KITTI (5.70-6.01 vs 5.67 %): not bundled (docs/model-card.md, session 39).
# Round 40 (session 40, seeds 76-77): runs/r40_a (Aloe and Cones, 15 %, top [52, 128], 1,020 steps: 15.15 / 5.88 % at
# step 750, 15.68 / 5.85 % at the last) and runs/r40_b (the same two plus 12 real OAK-D pairs with a pseudo ground truth
# from the bundled pipeline, scripts/pseudo_stereo.py, 30 %, scale [0.6, 1.0], 896 steps: 15.88 / 5.89 %); every file and
# soup worse than the start on KITTI (5.70-5.89 vs 5.67 %): not bundled (docs/model-card.md, session 40).
# Round 41 (session 41, seeds 78-80): runs/r41_a (Aloe and Cones, 15 %, top [52, 128], 995 steps: 15.23 / 5.75 % at the last
# step), runs/r41_b (the same with loss.edge_weight=1.0, seed 79, 850 steps: 16.01 / 5.69 %) and runs/r41_c (seed 80, the two
# plus the two real pairs labelled by a stronger matcher, scripts/teacher_stereo.py, data.real sources [auto, teacher],
# 20 %); see docs/model-card.md, session 41.
# Round 42 (session 42, seeds 81-82): runs/r42_a (41c's recipe with the teacher-labelled pairs, 1,097 steps: 15.14 / 5.86 % at
# the last step) and runs/r42_b (41a's, 1,090 steps: 16.05 / 5.92 %); every file and soup worse than the start on KITTI
# (5.76-5.92 vs 5.67 %): not bundled (docs/model-card.md, session 42). Next round: data.seed 83.
# Round 43 (session 43, seeds 83-84): runs/r43_a (frsnet_aa from its transplant, refinement 4x, 42a's data, 626 steps:
# 16.75 / 5.72 %) and runs/r43_b (42a's recipe at train.lr=1.25e-5, 1,200 steps: 15.02 / 5.70 %); the best soup (the start
# and 43b twice: 15.13 / 5.66 %) is within the snapshot swing: not bundled (docs/model-card.md, session 43). Next round:
# data.seed 85 with train.lr=1.25e-5 on the command line (train.lr below stays 2.5e-5, the rate of rounds 24-42).
# Round 44 (session 44, seeds 85-86, bf16 on an AVX-512 host): runs/r44_a and runs/r44_b, 43b's recipe (train.lr=1.25e-5)
# with two new seeds, 2,000 steps each: 44a's tail (steps 1800-2000) holds Middlebury at 14.93-15.10 % but KITTI swings
# 5.65-5.84 % (start 5.68 on this host); the tail's soup 14.96 / 5.69, the two legs' soup 14.97 / 5.67: Middlebury gains,
# KITTI does not: not bundled (docs/model-card.md, session 44).
# Round 45 (session 45, seeds 87-88): runs/r45_a and runs/r45_b, round 44's recipe with street 0.6 instead of 0.3 on the
# command line, 2,000 steps each: KITTI worse in every file (5.77-5.93 % against 5.68), Middlebury within the swing
# (15.04-15.63 %): not bundled (docs/model-card.md, session 45); street stays 0.3 (a 700-step control with street 0
# and 0.3, seeds 89-90, differed by 0.1 point of KITTI). Next round: data.seed 91 (and 92).
# Launch on one core (docs/training.md):
#   OMP_NUM_THREADS=1 frsnet train --config configs/campaign_frsnet_aa_fast.yaml
model: {name: frsnet_aa_fast}
init_weights: default
data:
  name: synthetic
  size: [192, 384]
  mode: photo          # round 7c: single-photograph pairs only (mixed = 70 % procedural layers) held on devval
  length: 100000
  seed: 91             # a fresh seed per round: rounds 1-45 used 0-90 (round 43: 83-84, round 44: 85-86, round 45: 87-90)
  max_disp: [8, 128]   # per-pair maximum, px: with two-pass batches the half-size pass sees at most 64 px
                       # (one-pass batches beyond 64 px teach the heads a positive bias: round 9)
  options: {photos: auto, camera: none, supersample: 2, street: 0.3}  # camera off since round 12; supersampled
                       # since 16; 30 % street-like photo pairs since round 30
  vflip: 0.0
val:
  name: synthetic
  split: val
  size: [192, 384]
  mode: mixed
  length: 24
  seed: 100000
  max_disp: [24, 128]
  every: 50
  batch_size: 4
val_real: {root: ../shared/devval, limit: 8, max_side: null, passes: 2}
seeding: {prob: 1.0, source: two_pass}  # every batch as inference's two passes (round 10)
train:
  steps: 500
  batch_size: 4
  lr: 2.5e-5          # rounds 24-25; rounds 22-23 ran 5e-5 (steadier than 1e-4, rounds 15-21; rounds 23-24 gained nothing)
  milestones: [500]   # constant: round 5's best snapshot came before its first decay
  max_seconds: 7200   # checkpoint, validate, export and stop; resume with the same command
  gamma: 0.5
  precision: auto     # bf16 where the CPU has bf16 arithmetic (AVX-512 BF16 / AMX: 1.35x the steps of fp32),
                      # fp32 elsewhere (AVX2: bf16 autocast 1.2x slower); round 36 scored bf16 beside fp32 on
                      # the same batches and found no difference beyond the snapshots' swing
  channels_last: true # NHWC: 1.06-1.19x pairs/s with frozen BatchNorm on the AMD CPU (session 24)
  grad_clip: 10.0
  num_threads: 1
  ema: 0.0            # the weight EMA never beat the best plain snapshot (rounds 7-8)
  freeze_bn: true     # BatchNorm statistics fixed at the bundle's (see the round-7 note above)
  num_workers: 1
  log_every: 10
  checkpoint_every: 50
  keep_checkpoints: 1
loss:
  weights: {}   # the defaults (round 14's probe); rounds 1-14 used coarse outputs 0.5, their levels 0.2
export: {snapshots: true}
log: {tensorboard: false, csv: true, progress: true}
out_dir: runs/campaign_r37
resume: auto
