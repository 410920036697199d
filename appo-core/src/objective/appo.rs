//! Augmented Proximal Policy Optimization (Dai, Ji, Yang, Zheng, Pan; AAAI 2023).
//!
//! # The objective
//! With the clipped reward surrogate (eq. 14) and the pessimistic clipped cost surrogates
//! (eq. 15) over a minibatch, and the linearised constraint of eq. (4–5) measured relative to the
//! limit,
//!
//! ```text
//! L_R(θ)    = mean_t min( r_t(θ)·A^R_t,    clip(r_t(θ), 1−ε, 1+ε)·A^R_t    )      (14)
//! L_ci(θ)   = mean_t max( r_t(θ)·A^ci_t,   clip(r_t(θ), 1−ε, 1+ε)·A^ci_t   )      (15)
//! e_i       = (J_ci(π_k) − b_i) / s_i,     s_i = b_i  (1 if b_i = 0)
//! φ_i(θ)    = e_i + m_i + H·(L_ci(θ) − mean_t A^ci_t) / s_i
//! P(λ,φ)    = σ/2 · ( max{ λ/σ + φ, 0 }² − λ²/σ² )
//! L(θ,λ,σ)  = −L_R(θ) + Σ_i (s_i/H) · P(λ_i, φ_i(θ))                                (16)
//! ```
//!
//! (`m_i ≥ 0` is a margin for the measurement's noise, on by default; `m_i = 0` is the
//! paper's φ; "A margin for the noise" below. With the damping, also on by default, the loss
//! uses `λ̂_i` for `λ_i`; "Damping the slow loop".) Its gradient (eq. 10) is
//! `−∇L_R + Σ_{i: φ_i ≥ −λ_i/σ} (λ_i + σ φ_i) ∇L_ci`: each cost surrogate is weighted by
//! `(λ_i + σ φ_i)₊`, the multiplier the next update would give. λ is thus a weight on the
//! centred per-step cost advantages next to the standardised reward advantages, the same kind
//! of number as PDO's multiplier (measured at the limit: 2.5–6 on `ball-circle` and
//! `point-goal`, 0.3–0.6 on `ant-run` in its old undiscounted units; see "Where these
//! measurements come from" below).
//!
//! # Sign of b̂
//! The paper prints `b̂ = J_c(π_old) − b`. The constraint it linearises (eq. 4–5) is
//! `φ = J_c(π_old) + surrogate − b ≤ 0`, so `φ = surrogate − (b − J_c(π_old))` and the quantity
//! subtracted from the surrogate is `b − J_c(π_old)`; that is what we use.
//!
//! # One scale for `L_c`, `J_c` and σ: the violation relative to the limit
//! `L_ci` is a per-step average of cost advantages; `J_ci` and `b_i` are costs per episode. Eq. (4)
//! bridges them with `1/(1−γ)`, exact for discounted costs; for undiscounted episode sums the
//! first-order change of `J_c` is `H · E_t[r_t A^c_t]` over the `H` steps an episode visits
//! (approximately: the cost advantages come from a GAE with γ_c < 1). `H` is
//! [`CostEstimate::horizon`] ([`crate::epoch::Horizon`]): `1/(1−γ)` exactly for a discounted
//! `J_c` (the Run tasks, eq. 4), else the mean length of the epoch's finished episodes; for
//! one-step tasks it is 1.
//!
//! The paper leaves the unit of `φ` — hence of ν, of the threshold `1/σ` and of σ itself — to the
//! task's cost. We divide by the limit: `e_i` and `φ_i` are violations relative to `b_i`, so σ_0
//! and the threshold mean the same on every task, and the penalty is multiplied by `s_i/H` so that
//! its gradient still weights `∇L_ci` by `(λ_i + σφ_i)₊`. With φ and ν in episodic units and
//! the former default σ_0 = 0.01, the threshold `1/σ_0 = 100` per episode is 33× the limit on
//! `ball-circle` (b = 3), 4× on `point-goal` (25), 97% on `ant-run` (103.12; 11% of its old
//! undiscounted limit of 877), so one σ_0 is a different controller on each task; measured on
//! that code on `ball-circle` (seed 0, 500 k steps), ν peaked at 84 and σ never left σ_0 (final
//! cost 0.43·b). A limit of 0 has no relative scale; there the violation stays in units of cost.
//!
//! # φ in the loss: a control variate for the minibatch
//! `L_ci(θ)` is a mean over a minibatch of 64 samples, and `H·L_ci/s_i` multiplies its sampling
//! noise: at the behaviour policy (`r = 1`) it is the minibatch mean of the centred `A^ci`, whose
//! rollout mean is exactly 0, but whose minibatch mean has a standard deviation of
//! `std(A^c)/8`. With the measured `std(A^c)` (0.5–5 on `ball-circle`, 2–7 on `point-goal`,
//! 1.3–1.7 on `ant-run`) that is ±10–100 relative violations on `ball-circle` (H/b = 500/3 =
//! 167) and ±10–35 on `point-goal` (H/b = 1000/25 = 40): `σφ` in the cost weight would jitter by
//! more than λ (on `ant-run`, H/b = 100/103.12 ≈ 1, it is ±0.2). We
//! subtract the minibatch mean of `A^ci` (a constant in θ, so the gradient is unchanged): `φ_i`
//! at the behaviour policy is then the measured `e_i` for every minibatch, and what remains is
//! the minibatch estimate of the change `mean_t (max(r_t A, clip(r_t) A) − A)`, whose noise
//! scales with `|r − 1| ≤ ε`.
//!
//! # Multiplier rules (Algorithm 1), and when they run
//! Algorithm 1 writes them inside the minibatch loop; with `J_c(π_k)` fixed during an update that
//! would repeat the same step once per minibatch, so they run once per update. They run *before*
//! the policy steps, on this rollout's `J_ci(π_k)`: the method of multipliers' order (the policy
//! `π_k` was fitted to the previous multiplier; its measured violation moves the multiplier; the
//! next subproblem is solved with the new one), one epoch less lag than updating after the policy
//! steps. With `e_i` this rollout's relative violation, λ^k and σ̄_k those in force:
//!
//! ```text
//! m_i = c·min( SE_{i,k−1}, 1 )                             (the margin; c = 0: none)
//! ν   = √ Σ_i max{ e_i + m_i, −λ_i/σ̄ }²                                             (17)
//! σ   = min( σ̄, κ/SE_{k−1} )                               (the σ in force, see below)
//! λ_i ← min( max{ λ_i + σ·min(e_i + m_i, 1/σ), 0 }, λ_max )                           (13)
//! σ̄   ← min(ρ σ̄, σ_max)   if ν > 1/σ̄                                                (17)
//! ```
//!
//! We first evaluated `φ` at the new policy (`e + H·L_c(θ_new)`, the textbook method of
//! multipliers), but that estimate is in-sample — the policy was just fitted to lower `L_c` on
//! this very data — and `H` multiplies its bias: on `point-goal` a surrogate of −0.03 per step
//! outweighed an excess of +15 per episode and drove λ to 0 while the cost stayed above the
//! limit. A non-finite `J_c` changes nothing.
//!
//! # σ in force: bounded by the noise of the measured violation
//! `J_ci(π_k)` is the mean over the rollout's finished episodes: ~20 on `ball-circle`, ~8 on
//! `point-goal` and `ant-run` at 10 000 steps per epoch, where the measurements of this section
//! were made (three times as many at the present default of 30 000). The best fixed σ differs
//! across tasks by more than an order of magnitude, and what decides it is the noise of `e`. Measured, seed 0:
//! on `ant-run` (old units; epoch-to-epoch spread of `e` ~0.01) σ = 1 holds the cost within
//! −6%…+7% of the limit after it first crosses it and within ±2.3% over the last 20 epochs
//! (1 M steps), while σ = 0.05 swings it between 0.58·b and 1.36·b over ~60 epochs (the lagging
//! multiplier of the paper's Fig. 3); on `ball-circle` (spread 1–7: episode costs are 0 or
//! bursts of 15–100; `point-goal`
//! ~0.9) σ growing from 1 to 10 drove λ to 73 and held the return at 3 (500 k steps, last tenth;
//! 11.5 at the old defaults), σ from 0.3 to 3 drove λ to 79 and the return to −1.4 (the cost
//! gradient then widens the policy: entropy 1.8 → 2.3), σ = 0.05 kept λ at 2.5 and the return
//! at 11. So σ is the paper's σ̄, grown by Algorithm 1, but the σ in
//! force is capped at `κ/SE`: measurement noise alone moves λ by at most κ per update (κ = 0.1),
//! wherever the task's noise lies. `SE` is the largest over the costs of a running estimate
//! of the standard deviation of one measurement of `e`, `√(EMA_β of (e_k − e_{k−1})²/2)` (β =
//! 0.8, about five epochs of memory; successive differences remove a slow drift, and a fast one
//! counts as uncertainty, which is what keeps λ still while early violations change by tens of
//! limits per epoch). The first rollout has no difference yet; its variance is taken as
//! `max(e², 1)` (one limit's worth). The paper's σ never decreases; the σ in force does, when
//! the measured noise rises: this is our departure, for the measurements above.
//!
//! The σ a violation is stepped with is fixed before that violation is measured: `SE_{k−1}`
//! comes from the rollouts before this one (the first has none, and its own size stands in).
//! Folding the new measurement in first, as this code did until 2026-12-22, shrinks exactly the
//! steps of the large excesses. Episode costs are skewed to the right (rare bursts of 15–100
//! on `ball-circle` against a limit of 3), so the rare large positive violations moved λ with a
//! smaller σ than the frequent small negative ones, and the integrator settled above the limit:
//! over the second half of the 10⁷-step runs of `results/2026-12-21-appo-1e7/` the cost's mean
//! was 0.99–1.10·b, 1.035·b over the runs (`results/2026-12-22-appo-oscillation/`); on the
//! closed loop of the test `skewed_noise_leaves_the_mean_cost_at_the_limit` (exponential
//! noise) 1.11·b, against 1.00·b with the σ decided beforehand. This is the stochastic-
//! approximation rule that a step size must not depend on the sample it multiplies. On the
//! tasks (`results/2026-12-22-appo-damping/`, 5·10⁶ steps, 3 seeds at the 6 limits of
//! `ball-circle` and `point-goal`) the second-half median moved from 1.035 to 1.024·b and the
//! tracking error from 0.552 to 0.529·b: in the predicted direction, within those runs' noise;
//! `ant-run` (2 M steps), where the bound no longer binds once λ moves, is unchanged.
//!
//! # A margin for the noise (on by default, c = 0.15)
//! The rules above are an integrator: λ stops moving where the mean measured violation is 0, so
//! the cost settles at the limit *in expectation*, and any window of it is above the limit about
//! half of the time. How far is set by the noise of the measurement itself: over the last tenth
//! of the 10⁷-step runs of `results/2026-12-22-appo-damping/` (33 epochs of 30 000 steps, 3
//! seeds), the epoch-to-epoch standard deviation of `J_c/b` is 0.57–0.65 on `ball-circle` and
//! 0.26–0.50 on `point-goal`, so even 99 independent epochs leave the three seeds' mean of the
//! final cost with a standard error of 0.06 and 0.03–0.05·b, and a controller centred on the
//! limit ends above 1.02·b in about a third of such measurements. `noise_margin` = c > 0
//! tightens the constraint by the measured noise: the rules and φ use `e_i + m_i`,
//! `m_i = c·min(SE_i, 1)`, so the cost settles `c` standard errors of one epoch below the limit.
//! `SE_i` is the running estimate of the noise bound, each cost's own, measured before this
//! rollout (so a large excess does not move its own margin); it is capped at one limit so that
//! the early epochs, whose violations change by tens of limits, cannot ask for a negative cost;
//! a limit of 0 (a cost that cannot be undercut) gets no margin. Where the noise bound binds
//! (σ = κ/SE) the margin adds a constant `c·κ` to each step of λ; where the measurement is quiet
//! it vanishes with it (`ant-run`'s SE of ~0.02 gives 0.3% of the limit at c = 0.15). The
//! closed-loop test `the_margin_holds_the_mean_cost_below_the_limit_by_c_times_the_noise` checks
//! that it settles at `(1 − m)·b`.
//!
//! Measured first without the damping below (d = 0; `results/2026-12-22-appo-margin/`, 10⁷
//! steps, seeds 0–2, `ball-circle` and `point-goal` at their default limits and 0.7×, 1.4×;
//! margins 0.04–0.08 over the second halves): the second-half mean cost moved as designed,
//! 0.977 → 0.939·b over the 18 runs, but the final tenth did not (median 1.008 → 0.997·b; 8 of
//! 18 seeds above 1.02·b with and without it): it is decided by excursions of a few tens of
//! epochs at 2–5× the limit, which a margin of 7% does not prevent. Cells in [0.85, 1.02]·b: 3
//! of 6 with and without; `point-goal`'s final return fell from 10.4 to 8.2 (mean of 9 runs).
//! Not adopted then.
//!
//! With the damping (d = 1), which removes most of those excursions, the margin moves the final
//! tenth as well (`results/2026-12-24-appo-damping-margin/`, the same cells and seeds, 10⁷
//! steps; d = 1 alone from `results/2026-12-22-appo-damping-1e7/`): over the 18 runs the
//! second-half median 0.977 → 0.915·b and the final median 0.974 → 0.918·b, the seeds' spread
//! unchanged (sd 0.064 against 0.062·b); cells in [0.85, 1.02]·b 6 of 6 against 5 of 6
//! (`ball-circle` 2.1, 3, 4.2: 0.87, 0.93, 0.85 (the lower edge) against 1.07, 0.94, 1.00;
//! `point-goal` 17.5, 25, 35: 0.96, 0.92, 0.99 against 0.93, 0.92, 1.01; `ant-run`, 2·10⁶
//! steps, margin 0.003·b: 1.00, 0.99, 0.99 against 1.01, 1.00, 1.00, so 9 of 9 cells against
//! 8); mean |J_c − b| below
//! PDO's at 7 of 9 either way (not `point-goal` 25 and 35, where it is the white noise of one
//! epoch's `J_c`); mean return over the six noisy cells 25.9 against 26.4 (`point-goal` 9.4
//! against 9.7). On the held-out cells (`ball-circle` 2.5, `point-goal`
//! 30, seeds 3–5), where the damping alone had ended just above the band (1.04 and 1.04·b),
//! 0.94 and 0.99·b (seeds' sd 0.12 and 0.16), returns 42.0 and 17.3 against 41.8 and 16.5: over
//! the eight cells of the two noisy tasks 8 in the band against 5 with the damping alone and 5
//! with neither. The default is c = 0.15 with d = 1. What it cannot remove is the noise of the
//! final tenth itself (a three-seed mean of 99 epochs has a standard error of about 0.06·b on
//! `ball-circle`, 0.03–0.05·b on `point-goal`, see above): a controller centred exactly in the
//! band, at 0.935·b, would still miss it in about one `ball-circle` cell of six.
//!
//! # Damping the slow loop (on by default, d = 1)
//! λ is an integrator, and the policy answers a change of its cost weight only after tens of
//! updates: the loop swings slowly (periods of 40–230 epochs in the 10⁷-step runs of
//! `results/2026-12-22-appo-oscillation/`), and each seed's final tenth (33 epochs, less than a
//! period) lands wherever its swing then is. The paper's own gradient weight, `(λ + σφ)₊`
//! (eq. 10), has a proportional part `σφ` beside the integral λ, but in the loss it is evaluated
//! on the in-sample surrogate, which the policy cancels within an update
//! (`results/2026-12-21-appo-ploss/`), and with the noise-bounded σ it is small. `damping` = d > 0
//! evaluates that proportional part on the measurement instead, smoothed over the noise bound's
//! memory β, with Algorithm 1's σ̄:
//!
//! ```text
//! ē_i ← β ē_i + (1 − β)(e_i + m_i)         (ē_i = e_i + m_i at the first rollout)
//! λ̂_i = λ_i + clamp( d·σ̄·ē_i, −λ_i, λ_i )
//! ```
//!
//! and the loss (16) and its weight (10) use λ̂ in place of λ; λ's rule (13), ν and σ̄ are
//! untouched, so the integrator still settles where the mean violation is 0. The clamp keeps λ̂
//! within `[0, 2λ]`: the term cannot weigh the cost before λ has learnt to (the early violations
//! of tens of limits would otherwise set the weight), and cannot reverse its sign. On the closed
//! loop of the tests (a policy that answers with 3% of the gap per update, Gaussian noise of
//! 0.4·b) d = 1 narrows the spread of 33-update means from 0.082 to 0.057·b at the same mean.
//! This is our departure from the text: the paper's weight is `λ + σφ` with φ in-sample.
//!
//! Measured (`results/2026-12-22-appo-damping-1e7/`, d = 1, 10⁷ steps on `ball-circle` and
//! `point-goal`, 2·10⁶ on `ant-run`, seeds 0–2 at each task's default limit and 0.7×, 1.4×,
//! against the same code at d = 0 from `results/2026-12-22-appo-damping/runs-a-1e7`; the final
//! cost is the mean of the last tenth, 3 seeds): cells in [0.85, 1.02]·b 8 of 9 against 6 of
//! 9 (`ball-circle` 2.1: 1.07 against 0.99; 3: 0.94 against 1.07; 4.2: 1.00 against 0.97;
//! `point-goal` 17.5: 0.93 against 1.06; 25: 0.92 against 1.02; 35: 1.01 against 0.94;
//! `ant-run` 1.01, 1.00, 1.00 against 1.00, 1.00, 0.98); the standard deviation of the seeds'
//! final costs, over the six noisy cells, 0.062 against 0.134·b, as in the first trial of the
//! same rule at 5·10⁶ steps (0.123 against 0.221, `results/2026-12-22-appo-damping/`,
//! variant b); the second-half median 0.977 against 0.976·b; mean |J_c − b| below PDO's at
//! 7 of 9 either way (not `point-goal` 25 and 35, where PDO's 0.27 and 0.23 stand against
//! 0.32 and 0.23); returns within a few percent (`point-goal` 8.4 against 10.5 at 25, 6.6
//! against 5.6 at 17.5). The same runs cut at shorter budgets: the spread is narrower from
//! 100 epochs on and the tracking error lower at every budget, but at 2–3·10⁶ steps the damped
//! cost is still above the limit in most cells (band 1 and 0 of 6, against 2 and 2 without).
//! Held out (`ball-circle` 2.5, `point-goal` 30, seeds 3–5, 10⁷ steps): 1.04 and 1.04·b with
//! the damping (seeds' sd 0.12 and 0.02), 0.97 and 0.98·b without (0.15 and 0.10): the spread
//! and the tracking error smaller again, but the centre just above the band, so over the eight
//! cells the band count is 5 of 8 either way. The default is d = 1, for its precision, with
//! the margin c = 0.15, which moves that centre into the band ("A margin for the noise");
//! `[appo] damping = 0` gives the rule without it.
//!
//! # The measurement: an epoch of 30 000 steps
//! The rules above run once per epoch on that epoch's `J_ci(π_k)`, so the epoch is the window of
//! the estimator, and the noise bound turns its noise directly into slowness: the multiplier's
//! drift per update is `κ·ē/SE`. With 10 000 steps per epoch (8–20 episodes), 3 seeds and 1 M
//! steps, the final cost (mean of the last tenth) on `ball-circle` at 2.1, 3 and 4.2 was 8.40,
//! 1.51 and 1.25·b and on `point-goal` at 17.5, 25 and 35 1.28, 1.16 and 1.07·b, with λ still
//! climbing at the end (`results/2026-12-20-appo-precision/`). The trainer's default is now the
//! authors' code's 30 000 steps per epoch (3× the episodes behind each `J_c`, a third of the
//! updates of λ); at 2 M steps, 3 seeds (`results/2026-12-20-appo-epoch30k/`): `ball-circle`
//! 1.96, 0.95, 0.98·b, `point-goal` 1.48, 0.84, 1.01·b, `ant-run` (72.184, 103.12, 144.368)
//! 1.00, 1.00, 0.98·b, mean |J_c − b| over the second half below PDO's at all nine limits. The
//! tightest limits (0.7×) still end above the limit with λ rising (`ball-circle` at 2.1: λ
//! 5.0–6.9 at 2 M steps, drifting ~0.1 per epoch); at 5 M steps `point-goal` at 17.5 reaches
//! 0.89·b and `ball-circle` at 2.1 1.23·b. What did not help,
//! measured on the same grid: κ = 0.3 (faster drift, 3× the noise: 1.45, 0.89, 0.77·b and 0.86,
//! 0.84, 1.04·b, lower returns), and a noise bound relative to λ (`κ·max(λ, 1)/SE`, seed 0 at
//! 30 000 steps: 1.60, 1.38 and 1.18·b at 2.1, 3 and 25); without the unit bound on λ's step it
//! winds λ up by positive feedback (λ 539 and 1000 on `ball-circle` at 2.1, 10 000 steps per
//! epoch, seeds 0 and 1). The runs and the code of these variants are in that folder's `dev/`.
//!
//! # Windup
//! While a violation exceeds the threshold `1/σ`, Algorithm 1 answers by growing σ̄, and the
//! multiplier integrates at most the threshold: λ moves by at most one unit per update. By
//! Proposition 1 (`ν ≈ |λ* − λ|/σ`), a violation beyond `1/σ` says λ is more than a unit from
//! λ*; a unit per update bounds how far λ runs ahead of a policy that cannot yet respond. The
//! noise bound already holds λ still through the early violations of the tasks (in the
//! `ball-circle`, `point-goal` and `ant-run` matrix of
//! `results/2026-12-15-appo-precision-attempt/` `σ·e` never exceeds 1, so this bound never acts
//! there; with κ = 0.4 it acts twice); it acts where the measurement is quiet and the policy
//! stuck. Measured on the analytic bandit pushed against its action bound by unconstrained PPO
//! (cost exactly 9 against 1, no gradient through the clamped actions): the
//! unbounded step wound λ up to 746 within 200 updates, the bounded one to 187. Neither start
//! recovers in 200 updates (the first came back only to sit at the cost floor of 0.25), so the
//! learning test starts from a loose limit instead.
//!
//! # Defaults
//! σ̄_0 = 1 (the threshold is a violation of 100% of the limit), ρ = 1.1, σ_max = 10, κ = 0.1,
//! β = 0.8, c = 0.15, d = 1, λ_0 = 0, λ_max = 1000: one set for every task, chosen from seed-0
//! runs of `ant-run` (σ = 1 above), `ball-circle` and `point-goal` at their default limits (c
//! and d from seeds 0–2 at three limits each, above), and checked on the analytic bandit at limits
//! 0.5, 1 and 2 (final cost within 2% of each, `cmdp::learning`).
//!
//! # Robustness (the paper's Appendix C)
//! Measured on this rule without the margin and the damping, c = 0 and d = 0
//! (`results/2026-12-22-appo-robustness/`, default limits, 2 M steps, seeds 0–2, one
//! hyper-parameter changed at a time; with the damping, σ̄ also sets the gain of its
//! proportional term: `results/2026-12-22-appo-damping-1e7/`; with the margin as well, at the
//! present defaults: `results/2026-12-24-appo-damping-margin/`, `ball-circle` 0.89–1.45·b and
//! `point-goal` 0.79–1.19·b at 2 M steps, within the seeds' spread of the defaults'). On `ball-circle` and `point-goal` the σ in
//! force is the noise bound `κ/SE` in every epoch (0.014–0.41 against σ̄ = 1…10), so σ̄₀ ×½…×4
//! and ρ 1.05 or 1.5 leave λ, σ, every cost and every return identical to the bit: only σ̄ and ν
//! differ (σ̄₀ ×¼ on `point-goal` binds in two seeds of three: 0.71 against 0.80·b). What
//! these noisy tasks do feel is κ: ×½ gives 1.77 and 0.84·b, ×2 1.14 and 0.53·b, against 0.80
//! and 0.80·b at κ = 0.1. On `ant-run`, whose measurement is quiet, σ̄ is in force (σ = σ̄ in 45
//! of 67 epochs at σ̄₀ = 1) and σ̄₀ ×¼…×4 end at 0.99–1.05·b, κ ×½ and ×2 at 1.00·b, tracking
//! error 0.01–0.07·b against PDO's 0.31. So the penalty's start and growth do not matter where
//! the noise bound binds and matter little where it does not; κ, our departure, is the one to
//! keep (on the noisy tasks ×½ or ×2 moves the final cost by tens of percent at this budget).
//!
//! # Where these measurements come from
//! The task runs cited here were made on 2026-12-15 (`results/2026-12-15-appo-precision-attempt/`,
//! its `README.md` and `dev/`), on code whose `ant-run` cost was the undiscounted episode sum of
//! the speed (limit 877 for 1000-step episodes, `H` = the maximum episode length, 1000); the
//! present `ant-run` cost is FOCOPS's discounted sum (limit 103.12, `H = 1/(1−γ)` = 100). The
//! design reads only `e = J_c/b − 1` and `H/b` (about 1 in both units), so it should carry over,
//! but every `ant-run` figure above is in the old units. `ball-circle` (500 steps) and
//! `point-goal` (1000 steps) episodes run to their length, so their `H` (then the maximum, now
//! the mean length) and their figures are unchanged. The bandit figures are this code's.
//! Re-measured on `ant-run` in the present units (2026-12-20, seed 0, 1 M steps, one run,
//! `results/2026-12-20-appo-precision-port/`): the cost first reaches the limit at epoch 49 of
//! 100, then stays within −8%…+8% of it (−6%…+7% over the last 20 epochs; last tenth 1.00·b),
//! with an epoch-to-epoch spread of `e` of ~0.02, λ between 0.1 and 0.5, σ in force rising from
//! 0.1 to σ̄ = 1 by epoch 22, and σ̄ never growing.
//!
//! # Ablations
//! σ → 0 turns the penalty into the plain Lagrangian term `λ φ` (PDO; [`super::lagrangian`]
//! implements OmniSafe's PPO-Lagrangian, which differs in form: a combined clipped advantage and
//! Adam on λ), and freezing λ at 0 gives the exterior-point method (EPM) of the paper's Figure 5:
//! [`Appo::exterior_point`].

use super::state::{finite, non_negative, positive};
use super::{
    CostEstimate, Objective, PolicyLoss, SampleGrad, SampleTerms, StateError, StateReader,
    StateWriter, clipped_max, clipped_min, ratio,
};
use crate::math;

/// APPO's hyper-parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AppoConfig {
    /// Initial multiplier λ_0 for every cost.
    pub lambda_init: f32,
    /// Upper bound on λ.
    pub lambda_max: f32,
    /// Initial penalty factor σ̄_0 (> 0), per unit of relative violation `(J_c − b)/b`.
    pub sigma_init: f32,
    /// Growth factor ρ ≥ 1 applied to σ̄ when ν > 1/σ̄ (Algorithm 1).
    pub rho: f32,
    /// Upper bound on σ̄.
    pub sigma_max: f32,
    /// κ > 0: the most that measurement noise alone may move λ in one update; the σ in force
    /// is `min(σ̄, κ/SE)`, SE the standard error of the measured relative violation.
    pub noise_step: f32,
    /// β ∈ [0, 1): the memory of the running estimate of that standard error, per epoch.
    pub noise_memory: f32,
    /// c ≥ 0: the rules hold the cost `c·min(SE_i, 1)` limits below the limit, `SE_i` the
    /// standard error of one measured relative violation. 0.15 is the default, 0 the paper's
    /// rule (no margin); see "A margin for the noise".
    pub noise_margin: f32,
    /// d ≥ 0: the loss's multiplier is `λ_i + clamp(d·σ̄·ē_i, −λ_i, λ_i)`, ē_i the running mean
    /// (memory β) of the measured violation: a proportional term beside the integrator λ. 1
    /// is the default, 0 the paper's rule; see "Damping the slow loop".
    pub damping: f32,
    /// Update λ by eq. (13); `false` is the exterior-point ablation (λ stays 0).
    pub update_lambda: bool,
}

impl Default for AppoConfig {
    /// σ̄_0 = 1, ρ = 1.1, σ_max = 10, κ = 0.1, β = 0.8, c = 0.15, d = 1; see the module doc for the
    /// measurements behind each.
    fn default() -> Self {
        Self {
            lambda_init: 0.0,
            lambda_max: 1000.0,
            sigma_init: 1.0,
            rho: 1.1,
            sigma_max: 10.0,
            noise_step: 0.1,
            noise_memory: 0.8,
            noise_margin: 0.15,
            damping: 1.0,
            update_lambda: true,
        }
    }
}

/// A configuration error, naming the field.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AppoConfigError {
    /// σ̄_0 must be finite and positive.
    SigmaInit(f32),
    /// ρ must be finite and at least 1.
    Rho(f32),
    /// σ_max must be finite and at least σ̄_0.
    SigmaMax(f32),
    /// λ_0 must be finite and non-negative.
    LambdaInit(f32),
    /// λ_max must be finite and at least λ_0.
    LambdaMax(f32),
    /// κ must be finite and positive.
    NoiseStep(f32),
    /// β must lie in `[0, 1)`.
    NoiseMemory(f32),
    /// c must be finite and non-negative.
    NoiseMargin(f32),
    /// d must be finite and non-negative.
    Damping(f32),
}

impl core::fmt::Display for AppoConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::SigmaInit(v) => write!(f, "sigma_init must be > 0, got {v}"),
            Self::Rho(v) => write!(f, "rho must be >= 1, got {v}"),
            Self::SigmaMax(v) => write!(f, "sigma_max must be >= sigma_init, got {v}"),
            Self::LambdaInit(v) => write!(f, "lambda_init must be >= 0, got {v}"),
            Self::LambdaMax(v) => write!(f, "lambda_max must be >= lambda_init, got {v}"),
            Self::NoiseStep(v) => write!(f, "noise_step must be > 0, got {v}"),
            Self::NoiseMemory(v) => write!(f, "noise_memory must lie in [0, 1), got {v}"),
            Self::NoiseMargin(v) => write!(f, "noise_margin must be >= 0, got {v}"),
            Self::Damping(v) => write!(f, "damping must be >= 0, got {v}"),
        }
    }
}

impl core::error::Error for AppoConfigError {}

/// `P(λ, φ) = σ/2 (max{λ/σ + φ, 0}² − λ²/σ²)` of eq. (16), in the form that does not cancel:
/// `λφ + σφ²/2` where `λ + σφ > 0`, else `−λ²/(2σ)`.
fn multiplier_penalty(lambda: f32, sigma: f32, phi: f32) -> f32 {
    if lambda + sigma * phi > 0.0 {
        lambda * phi + 0.5 * sigma * phi * phi
    } else if lambda == 0.0 {
        0.0
    } else {
        -lambda * lambda / (2.0 * sigma)
    }
}

/// The scale `s_i` that makes a violation relative: the limit, or one unit of cost for a limit
/// of 0 (where no relative scale exists).
pub fn cost_scale(limit: f32) -> f32 {
    if limit > 0.0 { limit } else { 1.0 }
}

/// Eq. (17): `ν = √Σ_i max{e_i, −λ_i/σ}²` for relative violations `e_i`.
pub fn violation_degree<const M: usize>(excess: &[f32; M], lambda: &[f32; M], sigma: f32) -> f32 {
    let mut sum = 0.0;
    for i in 0..M {
        let v = math::max(excess[i], -lambda[i] / sigma);
        sum += v * v;
    }
    math::sqrt(sum)
}

/// What APPO carries from one update to the next.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AppoState<const M: usize> {
    /// Lagrange multipliers λ_i (eq. 13).
    pub lambda: [f32; M],
    /// The penalty factor σ in force for this update (eq. 13, 16): `min(σ̄, κ/SE)`.
    pub sigma: f32,
    /// Algorithm 1's penalty factor σ̄, grown by ρ while ν > 1/σ̄.
    pub sigma_bar: f32,
    /// The last constraint-violation degree ν (eq. 17).
    pub nu: f32,
    /// This rollout's relative violations `e_i = (J_ci(π_k) − b_i)/s_i`.
    pub excess: [f32; M],
    /// The margin `m_i = c·min(SE_i, 1)` of this update (0 for a limit of 0), `SE_i` as measured
    /// before this rollout: the rules and φ use `e_i + m_i`.
    pub margin: [f32; M],
    /// Running mean of `(e_k − e_{k−1})²/2` per cost: the variance of one measurement of `e`.
    pub noise_var: [f32; M],
    /// Running mean ē_i (memory β) of `e_i + m_i`, the violation the rules step on; the
    /// damping's proportional term is `d·σ̄·ē_i`.
    pub smoothed: [f32; M],
    /// Rollouts measured so far (0: `excess` and `noise_var` hold nothing yet).
    pub measured: u32,
}

/// The APPO objective and its multiplier state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Appo<const M: usize> {
    config: AppoConfig,
    state: AppoState<M>,
}

impl<const M: usize> Appo<M> {
    /// APPO with validated hyper-parameters.
    pub fn new(config: AppoConfig) -> Result<Self, AppoConfigError> {
        if !(config.sigma_init.is_finite() && config.sigma_init > 0.0) {
            return Err(AppoConfigError::SigmaInit(config.sigma_init));
        }
        if !(config.rho.is_finite() && config.rho >= 1.0) {
            return Err(AppoConfigError::Rho(config.rho));
        }
        if !(config.sigma_max.is_finite() && config.sigma_max >= config.sigma_init) {
            return Err(AppoConfigError::SigmaMax(config.sigma_max));
        }
        if !(config.lambda_init.is_finite() && config.lambda_init >= 0.0) {
            return Err(AppoConfigError::LambdaInit(config.lambda_init));
        }
        if !(config.lambda_max.is_finite() && config.lambda_max >= config.lambda_init) {
            return Err(AppoConfigError::LambdaMax(config.lambda_max));
        }
        if !(config.noise_step.is_finite() && config.noise_step > 0.0) {
            return Err(AppoConfigError::NoiseStep(config.noise_step));
        }
        if !(0.0..1.0).contains(&config.noise_memory) {
            return Err(AppoConfigError::NoiseMemory(config.noise_memory));
        }
        if !(config.noise_margin.is_finite() && config.noise_margin >= 0.0) {
            return Err(AppoConfigError::NoiseMargin(config.noise_margin));
        }
        if !(config.damping.is_finite() && config.damping >= 0.0) {
            return Err(AppoConfigError::Damping(config.damping));
        }
        let lambda = if config.update_lambda {
            config.lambda_init
        } else {
            0.0
        };
        Ok(Self {
            config,
            state: AppoState {
                lambda: [lambda; M],
                sigma: config.sigma_init,
                sigma_bar: config.sigma_init,
                nu: 0.0,
                excess: [0.0; M],
                margin: [0.0; M],
                noise_var: [0.0; M],
                smoothed: [0.0; M],
                measured: 0,
            },
        })
    }

    /// The exterior-point method: APPO's penalty with λ fixed at 0.
    pub fn exterior_point(config: AppoConfig) -> Result<Self, AppoConfigError> {
        Self::new(AppoConfig {
            update_lambda: false,
            ..config
        })
    }

    /// The hyper-parameters.
    pub fn config(&self) -> &AppoConfig {
        &self.config
    }

    /// λ, σ, σ̄, ν and the violation statistics.
    pub fn state(&self) -> &AppoState<M> {
        &self.state
    }

    /// Replaces λ, σ and σ̄ (tests, warm starts); the violation statistics are kept.
    pub fn set_multipliers(&mut self, lambda: [f32; M], sigma: f32) {
        self.state.lambda = lambda;
        self.state.sigma = sigma;
        self.state.sigma_bar = sigma;
    }

    /// Takes in this rollout's relative violations: the σ in force, `min(σ̄, κ/SE)` with `SE`
    /// the largest standard error over the costs *as measured before this rollout*, each
    /// cost's margin from its own standard error measured before this rollout, then the
    /// running noise variance with this rollout folded in. (The first rollout has no earlier
    /// measurement; its own size stands in, see "σ in force".)
    fn measure(&mut self, excess: [f32; M], limit: &[f32; M]) {
        let beta = self.config.noise_memory;
        let margin = self.config.noise_margin;
        let state = &mut self.state;
        let first = state.measured == 0;
        let earlier = state.noise_var;
        for i in 0..M {
            state.noise_var[i] = if first {
                // No difference yet: one limit's worth of uncertainty, |e| ≤ 1 typical.
                math::max(excess[i] * excess[i], 1.0)
            } else {
                let d = excess[i] - state.excess[i];
                beta * state.noise_var[i] + (1.0 - beta) * 0.5 * d * d
            };
        }
        state.excess = excess;
        state.measured = state.measured.saturating_add(1);
        // The variances the step is sized with: those before this rollout (its own, if first).
        let basis = if first { state.noise_var } else { earlier };
        for i in 0..M {
            // A limit of 0 cannot be undercut: no margin there.
            state.margin[i] = if limit[i] > 0.0 {
                margin * math::min(math::sqrt(basis[i]), 1.0)
            } else {
                0.0
            };
            let tightened = excess[i] + state.margin[i];
            state.smoothed[i] = if first {
                tightened
            } else {
                beta * state.smoothed[i] + (1.0 - beta) * tightened
            };
        }
        let se = math::sqrt(largest(&basis));
        state.sigma = if self.config.noise_step < state.sigma_bar * se {
            self.config.noise_step / se
        } else {
            state.sigma_bar
        };
    }
}

impl<const M: usize> Appo<M> {
    /// The multipliers the loss uses: λ_i plus the proportional term `clamp(d·σ̄·ē_i, −λ_i, λ_i)`
    /// (see "Damping the slow loop"); at d = 0 the term is ±0 and λ̂ = λ to the bit.
    pub fn loss_multipliers(&self) -> [f32; M] {
        let mut lambda = self.state.lambda;
        let gain = self.config.damping * self.state.sigma_bar;
        for (l, &e) in lambda.iter_mut().zip(&self.state.smoothed) {
            *l += math::min(math::max(gain * e, -*l), *l);
        }
        lambda
    }
}

/// The largest of the (non-negative) variances.
fn largest<const M: usize>(var: &[f32; M]) -> f32 {
    let mut out = 0.0f32;
    for &v in var {
        out = math::max(out, v);
    }
    out
}

impl<const M: usize> Objective<M> for Appo<M> {
    fn name(&self) -> &'static str {
        if self.config.update_lambda {
            "appo"
        } else {
            "epm"
        }
    }

    /// The multiplier rules, before the policy steps, on this rollout's `J_c(π_k)`.
    fn before_update(&mut self, costs: &CostEstimate<M>) {
        let mut excess = [0.0f32; M];
        for i in 0..M {
            excess[i] = (costs.episode_cost[i] - costs.limit[i]) / cost_scale(costs.limit[i]);
        }
        if excess.iter().any(|e| !e.is_finite()) {
            return;
        }
        self.measure(excess, &costs.limit);
        let sigma = self.state.sigma;
        let sigma_bar = self.state.sigma_bar;
        // The violation of the constraint tightened by the margin (see "A margin for the noise").
        for i in 0..M {
            excess[i] += self.state.margin[i];
        }
        // Eq. (17) with λ^k and Algorithm 1's σ̄_k.
        let nu = violation_degree(&excess, &self.state.lambda, sigma_bar);
        // Eq. (13) with the σ in force; a violation beyond the threshold 1/σ moves λ by at most
        // one unit (see "Windup").
        if self.config.update_lambda {
            for i in 0..M {
                let step = sigma * math::min(excess[i], 1.0 / sigma);
                let raised = math::max(self.state.lambda[i] + step, 0.0);
                self.state.lambda[i] = math::min(raised, self.config.lambda_max);
            }
        }
        // Algorithm 1: grow σ̄ while the violation exceeds the threshold ε_k = 1/σ̄_k.
        if nu > 1.0 / sigma_bar {
            self.state.sigma_bar = math::min(sigma_bar * self.config.rho, self.config.sigma_max);
        }
        self.state.nu = nu;
    }

    fn policy_loss(
        &self,
        costs: &CostEstimate<M>,
        samples: &[SampleTerms<M>],
        clip: f32,
        grads: &mut [SampleGrad],
    ) -> PolicyLoss<M> {
        let n = samples.len() as f32;
        let sigma = self.state.sigma;
        let lambda = self.loss_multipliers();
        let mut out = PolicyLoss::default();
        let mut change = [0.0f32; M];
        // Eq. (14) and (15): minibatch means of the surrogates; `change` is L_ci less the
        // minibatch mean of A^ci (the rollout's is 0), the control variate of φ.
        for s in samples {
            let r = ratio(s.log_ratio);
            out.reward_surrogate += clipped_min(r, s.reward_advantage, clip).0;
            for i in 0..M {
                let c = clipped_max(r, s.cost_advantage[i], clip).0;
                out.cost_surrogate[i] += c;
                change[i] += c - s.cost_advantage[i];
            }
            if (r - 1.0).abs() > clip {
                out.clip_fraction += 1.0;
            }
        }
        out.reward_surrogate /= n;
        out.cost_surrogate.iter_mut().for_each(|c| *c /= n);
        change.iter_mut().for_each(|c| *c /= n);
        out.clip_fraction /= n;

        // Eq. (16) on the relative scale, and the weight (λ_i + σ φ_i)₊ of ∇L_ci (eq. 10).
        let mut penalty = 0.0;
        let mut weight = [0.0f32; M];
        for i in 0..M {
            let scale = cost_scale(costs.limit[i]);
            let excess = self.state.excess[i] + self.state.margin[i];
            let phi = excess + costs.horizon * change[i] / scale;
            penalty += scale * multiplier_penalty(lambda[i], sigma, phi);
            weight[i] = math::max(lambda[i] + sigma * phi, 0.0);
        }
        out.loss = -out.reward_surrogate + penalty / costs.horizon;

        for (s, d) in samples.iter().zip(grads.iter_mut()) {
            let r = ratio(s.log_ratio);
            let mut dratio = -clipped_min(r, s.reward_advantage, clip).1;
            for i in 0..M {
                dratio += weight[i] * clipped_max(r, s.cost_advantage[i], clip).1;
            }
            // ∂r/∂ln π = r.
            d.log_prob = dratio * r / n;
        }
        out
    }

    /// λ_i, the σ in force, σ̄, each cost's standard error `√noise_var_i` of the measured
    /// relative violation (the largest sets the noise bound κ/SE), each cost's margin, the
    /// smoothed violation ē_i, the multipliers the loss uses and ν.
    fn metrics(&self, visit: &mut dyn FnMut(&'static str, &[f32])) {
        visit("lambda", &self.state.lambda);
        visit("sigma", &[self.state.sigma]);
        visit("sigma_bar", &[self.state.sigma_bar]);
        visit("violation_se", &self.state.noise_var.map(math::sqrt));
        visit("margin", &self.state.margin);
        visit("smoothed_violation", &self.state.smoothed);
        visit("loss_lambda", &self.loss_multipliers());
        visit("nu", &[self.state.nu]);
    }

    fn save_state(&self, out: &mut StateWriter<'_>) -> Result<(), StateError> {
        let s = &self.state;
        out.f32s(&s.lambda)?;
        out.f32(s.sigma)?;
        out.f32(s.sigma_bar)?;
        out.f32(s.nu)?;
        out.f32s(&s.excess)?;
        out.f32s(&s.margin)?;
        out.f32s(&s.noise_var)?;
        out.f32s(&s.smoothed)?;
        out.u32(s.measured)
    }

    fn load_state(&mut self, input: &mut StateReader<'_>) -> Result<(), StateError> {
        let lambda = input.f32s("lambda", non_negative)?;
        let sigma = input.f32("sigma", positive)?;
        let sigma_bar = input.f32("sigma_bar", positive)?;
        let nu = input.f32("nu", non_negative)?;
        let excess = input.f32s("excess", finite)?;
        let margin = input.f32s("margin", non_negative)?;
        let noise_var = input.f32s("noise_var", non_negative)?;
        let smoothed = input.f32s("smoothed", finite)?;
        let measured = input.u32()?;
        if !self.config.update_lambda && lambda.iter().any(|&l| l != 0.0) {
            return Err(StateError::Invalid { field: "lambda" });
        }
        if sigma > sigma_bar {
            return Err(StateError::Invalid { field: "sigma" });
        }
        self.state = AppoState {
            lambda,
            sigma,
            sigma_bar,
            nu,
            excess,
            margin,
            noise_var,
            smoothed,
            measured,
        };
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    extern crate std;

    use super::*;
    use crate::objective::test_support::check_gradient;

    fn samples() -> [SampleTerms<2>; 5] {
        [
            SampleTerms {
                log_ratio: 0.05,
                kl: 0.0,
                reward_advantage: 1.0,
                cost_advantage: [0.5, -0.2],
            },
            SampleTerms {
                log_ratio: 0.4,
                kl: 0.0,
                reward_advantage: 1.0,
                cost_advantage: [0.8, 0.3],
            },
            SampleTerms {
                log_ratio: 0.4,
                kl: 0.0,
                reward_advantage: -1.0,
                cost_advantage: [-0.6, 0.1],
            },
            SampleTerms {
                log_ratio: -0.4,
                kl: 0.0,
                reward_advantage: -0.7,
                cost_advantage: [0.9, -0.4],
            },
            SampleTerms {
                log_ratio: -0.1,
                kl: 0.0,
                reward_advantage: 0.7,
                cost_advantage: [-0.3, 0.6],
            },
        ]
    }

    /// Limits 25 and H = 10 for the loss tests.
    fn costs(episode_cost: [f32; 2]) -> CostEstimate<2> {
        CostEstimate {
            episode_cost,
            limit: [25.0, 25.0],
            horizon: 10.0,
        }
    }

    /// APPO with λ and σ = σ̄ in force, having measured `costs`, with a noise margin c = 0.15
    /// and damping d = 1 so that the loss tests check both: the margin in φ, and the loss's
    /// multiplier `λ̂ = λ + clamp(σ·ē, −λ, λ)` with ē = e + m (one measurement).
    fn appo_at(lambda: [f32; 2], sigma: f32, costs: &CostEstimate<2>) -> Appo<2> {
        let mut a = Appo::new(AppoConfig {
            sigma_init: sigma,
            sigma_max: sigma.max(1.0),
            noise_margin: 0.15,
            damping: 1.0,
            ..Default::default()
        })
        .unwrap();
        a.before_update(costs);
        a.set_multipliers(lambda, sigma);
        a
    }

    /// `φ_i = e_i + m_i + H·(L_ci − mean_t A^ci_t)/b_i` in `f64`, straight from the
    /// definitions, with the margins `m` the objective holds.
    fn phi_by_hand(
        s: &[SampleTerms<2>],
        costs: &CostEstimate<2>,
        clip: f64,
        margin: [f32; 2],
    ) -> [f64; 2] {
        let n = s.len() as f64;
        core::array::from_fn(|i| {
            let b = f64::from(costs.limit[i]);
            let mut change = 0.0;
            for t in s {
                let r = libm::exp(f64::from(t.log_ratio));
                let a = f64::from(t.cost_advantage[i]);
                let clipped = r.clamp(1.0 - clip, 1.0 + clip);
                change += (r * a).max(clipped * a) - a;
            }
            (f64::from(costs.episode_cost[i]) - b) / b
                + f64::from(margin[i])
                + f64::from(costs.horizon) * change / n / b
        })
    }

    #[test]
    fn gradient_matches_finite_differences_on_both_sides_of_the_max() {
        let s = samples();
        // Cost 0 active (above the limit), cost 1 inactive (far below it, λ small).
        let c = costs([30.0, 0.0]);
        for sigma in [0.05, 0.5, 2.0] {
            check_gradient(&appo_at([0.3, 0.01], sigma, &c), &c, &s, 0.2);
        }
    }

    /// Eq. (10): the policy gradient is `−∇L_R + Σ_i (λ_i + σφ_i)₊ ∇L_ci`, φ from the
    /// definitions.
    #[test]
    fn gradient_is_reward_plus_multiplier_weighted_cost_gradient() {
        let s = samples();
        let clip = 0.2;
        let n = s.len();
        for (episode_cost, lambda) in [([40.0, 10.0], [0.2, 0.0]), ([5.0, 24.0], [0.0, 3.0])] {
            let c = costs(episode_cost);
            let sigma = 0.4;
            let a = appo_at(lambda, sigma, &c);
            let lambda = a.loss_multipliers();
            let mut got = [SampleGrad::default(); 5];
            a.policy_loss(&c, &s, clip, &mut got);
            let phi = phi_by_hand(&s, &c, f64::from(clip), a.state().margin);
            for t in 0..n {
                let r = ratio(s[t].log_ratio);
                let mut want = -clipped_min(r, s[t].reward_advantage, clip).1;
                for i in 0..2 {
                    let w = (lambda[i] + sigma * phi[i] as f32).max(0.0);
                    want += w * clipped_max(r, s[t].cost_advantage[i], clip).1;
                }
                want *= r / n as f32;
                assert!(
                    (got[t].log_prob - want).abs() < 1e-6,
                    "sample {t}: {} vs {want}",
                    got[t].log_prob
                );
            }
        }
    }

    /// The loss, the surrogates and the clip fraction the objective reports, against `f64`
    /// sums of the definitions: `−L_R + Σ_i (b_i/H)·P(λ_i, σ, φ_i)`.
    #[test]
    fn reported_loss_and_clip_fraction_by_hand() {
        let s = samples();
        let clip = 0.2f64;
        let c = costs([40.0, 10.0]);
        let (lambda, sigma) = ([0.2f32, 1.5], 0.4f32);
        let a = appo_at(lambda, sigma, &c);
        let mut d = [SampleGrad::default(); 5];
        let got = a.policy_loss(&c, &s, clip as f32, &mut d);
        let n = s.len() as f64;
        let (mut reward, mut cost, mut outside) = (0.0, [0.0; 2], 0.0);
        for t in &s {
            let r = libm::exp(f64::from(t.log_ratio));
            let clipped = r.clamp(1.0 - clip, 1.0 + clip);
            let adv = f64::from(t.reward_advantage);
            reward += (r * adv).min(clipped * adv) / n;
            for i in 0..2 {
                let adv = f64::from(t.cost_advantage[i]);
                cost[i] += (r * adv).max(clipped * adv) / n;
            }
            if (r - 1.0).abs() > clip {
                outside += 1.0;
            }
        }
        // Ratios 1.05, 1.49, 1.49, 0.67, 0.90: three lie outside [0.8, 1.2].
        assert_eq!(outside, 3.0);
        assert_eq!(got.clip_fraction, 0.6);
        assert_eq!(
            a.state().margin,
            [0.15, 0.15],
            "c·min(SE, 1), SE = 1 at first"
        );
        let phi = phi_by_hand(&s, &c, clip, a.state().margin);
        let lambda = a.loss_multipliers();
        let mut loss = -reward;
        for i in 0..2 {
            let (l, sg) = (f64::from(lambda[i]), f64::from(sigma));
            let hinge = (l / sg + phi[i]).max(0.0);
            loss += 25.0 / 10.0 * 0.5 * sg * (hinge * hinge - (l / sg) * (l / sg));
        }
        assert!((f64::from(got.reward_surrogate) - reward).abs() < 1e-6);
        for i in 0..2 {
            assert!((f64::from(got.cost_surrogate[i]) - cost[i]).abs() < 1e-6);
        }
        assert!(
            (f64::from(got.loss) - loss).abs() < 1e-5 * (1.0 + loss.abs()),
            "loss {} vs {loss}",
            got.loss
        );
    }

    /// The clip fraction counts ratios strictly outside `[1 − ε, 1 + ε]`: a ratio on the bound
    /// is inside. With ε set to exactly `r − 1` of the first sample (exact in `f32` for r in
    /// [1, 2)), that sample is not counted; the others (ratios 1.49, 1.49, 0.67, 0.90 against
    /// ε ≈ 0.051) are.
    #[test]
    fn a_ratio_on_the_clip_bound_is_not_clipped() {
        let s = samples();
        let c = costs([40.0, 10.0]);
        let a = appo_at([0.2, 1.5], 0.4, &c);
        let clip = ratio(s[0].log_ratio) - 1.0;
        let mut d = [SampleGrad::default(); 5];
        let got = a.policy_loss(&c, &s, clip, &mut d);
        assert_eq!(got.clip_fraction, 0.8);
    }

    /// At the behaviour policy (all ratios 1) φ is the measured violation whatever the
    /// minibatch's mean cost advantage: the control variate removes the minibatch's sampling
    /// noise (a plain `H·L_c` would add `H·mean(A^c)/b` to φ).
    #[test]
    fn phi_at_the_behaviour_policy_is_the_measured_violation_for_any_minibatch() {
        let c = costs([30.0, 20.0]);
        let (lambda, sigma) = ([0.5f32, 0.5], 2.0f32);
        let a = appo_at(lambda, sigma, &c);
        // e = (0.2, −0.2), margins 0.15·min(SE, 1) = 0.15 (the first variance is max(e², 1)),
        // ē = e + m = (0.35, −0.05): λ̂ = (0.5 + min(2·0.35, 0.5), 0.5 − 2·0.05) = (1, 0.4);
        // weights (1 + 2·0.35, 0.4 − 2·0.05) = (1.7, 0.3).
        assert_eq!(a.loss_multipliers(), [1.0, 0.4]);
        let weight = [1.7f32, 0.3];
        for shift in [0.0f32, 3.0, -7.0] {
            let mut s = samples();
            for t in s.iter_mut() {
                t.log_ratio = 0.0;
                t.cost_advantage[0] += shift;
                t.cost_advantage[1] -= shift;
            }
            let mut d = [SampleGrad::default(); 5];
            a.policy_loss(&c, &s, 0.2, &mut d);
            for (t, g) in s.iter().zip(&d) {
                let want = (-t.reward_advantage
                    + weight[0] * t.cost_advantage[0]
                    + weight[1] * t.cost_advantage[1])
                    / 5.0;
                assert!((g.log_prob - want).abs() < 1e-6, "shift {shift}: {g:?}");
            }
        }
    }

    #[test]
    fn inactive_penalty_contributes_nothing() {
        let s = samples();
        // Far below the limit with λ = 0: the max is 0 and the loss is −L_R alone.
        let c = CostEstimate {
            episode_cost: [0.0, 0.0],
            limit: [25.0, 25.0],
            horizon: 1.0,
        };
        let a = appo_at([0.0, 0.0], 3.0, &c);
        let mut d = [SampleGrad::default(); 5];
        let l = a.policy_loss(&c, &s, 0.2, &mut d);
        assert_eq!(l.loss, -l.reward_surrogate);
    }

    #[test]
    fn stable_penalty_equals_the_paper_form() {
        for (lambda, sigma, phi) in [
            (0.5f32, 0.2f32, 3.0f32),
            (2.0, 0.5, -10.0),
            (2.0, 0.25, -10.0),
            (0.0, 1.0, -1.0),
            (1.0, 4.0, 0.1),
        ] {
            let base = lambda / sigma;
            let shifted = (base + phi).max(0.0);
            let paper = 0.5 * sigma * (shifted * shifted - base * base);
            assert!((multiplier_penalty(lambda, sigma, phi) - paper).abs() < 1e-5);
        }
        // σ → 0 leaves the Lagrangian term λφ (PDO).
        assert!((multiplier_penalty(2.0, 1e-6, 3.0) - 6.0).abs() < 1e-4);
    }

    /// Eq. (17) by hand in each branch of its max. The first case would fail with the sign of
    /// `−λ/σ` flipped (cost 1's `max{−0.2, +0.5}` would give ν = √0.5) and with the sum of
    /// squares turned into a product (ν = √(0.25·0.04) = 0.1); the second takes the `−λ/σ`
    /// branch (a satisfied constraint whose λ > 0 caps how much slack counts).
    #[test]
    fn violation_degree_by_hand_in_each_branch() {
        // Both on the `e` branch: max(0.5, −0.25) = 0.5, max(−0.2, −0.5) = −0.2;
        // ν = √(0.25 + 0.04).
        let nu = violation_degree(&[0.5, -0.2], &[1.0, 2.0], 4.0);
        assert!((nu - 0.29f32.sqrt()).abs() < 1e-6, "{nu}");
        // Cost 0 on the `−λ/σ` branch: max(−0.8, −0.3) = −0.3; cost 1: max(0.1, 0) = 0.1;
        // ν = √(0.09 + 0.01).
        let nu = violation_degree(&[-0.8, 0.1], &[1.2, 0.0], 4.0);
        assert!((nu - 0.1f32.sqrt()).abs() < 1e-6, "{nu}");
        // λ = 0 below the limit: the slack takes the violation, ν = 0.
        assert_eq!(violation_degree(&[-0.5], &[0.0], 1.0), 0.0);
    }

    /// λ, σ̄, σ and the noise estimate over four rollouts, against values computed by hand
    /// (limits 25, κ = 0.05, β = 0.5, σ̄_0 = 0.2, ρ = 1.5, σ_max = 0.4).
    #[test]
    fn multiplier_rules_step_by_step() {
        let mut a = Appo::<2>::new(AppoConfig {
            lambda_init: 0.5,
            lambda_max: 100.0,
            sigma_init: 0.2,
            rho: 1.5,
            sigma_max: 0.4,
            noise_step: 0.05,
            noise_memory: 0.5,
            noise_margin: 0.0,
            damping: 0.0,
            update_lambda: true,
        })
        .unwrap();
        let close = |got: f32, want: f64, what: &str| {
            assert!(
                (f64::from(got) - want).abs() < 1e-5,
                "{what}: {got} vs {want}"
            );
        };
        // e = (0.2, −0.6); first rollout: variance max(e², 1) = 1, SE 1, σ = min(0.2, 0.05/1);
        // ν = √(0.2² + 0.6²) = 0.632 < 1/σ̄ = 5; λ = (0.5 + 0.05·0.2, 0.5 − 0.05·0.6).
        a.before_update(&costs([30.0, 10.0]));
        let m = *a.state();
        close(m.sigma, 0.05, "σ 1");
        close(m.nu, 0.632_455_5, "ν 1");
        close(m.lambda[0], 0.51, "λ0 1");
        close(m.lambda[1], 0.47, "λ1 1");
        assert_eq!(m.sigma_bar, 0.2);
        // e = (0.4, −0.6): σ from the variance measured before it (1, SE 1) is again 0.05,
        // λ = (0.51 + 0.05·0.4, 0.47 − 0.05·0.6); then the differences (0.2, 0) give variances
        // (0.5·1 + 0.5·0.02, 0.5·1 + 0) = (0.51, 0.5); ν = √(0.16 + 0.36) = 0.7211.
        a.before_update(&costs([35.0, 10.0]));
        let m = *a.state();
        close(m.sigma, 0.05, "σ 2");
        close(m.noise_var[0], 0.51, "var0 2");
        close(m.noise_var[1], 0.5, "var1 2");
        close(m.nu, 0.721_110_3, "ν 2");
        close(m.lambda[0], 0.53, "λ0 2");
        close(m.lambda[1], 0.44, "λ1 2");
        // e = (7, −0.6): σ = 0.05/√0.51 = 0.070014 (the jump does not shrink its own step),
        // λ0 = 0.53 + 0.070014·7; the variance becomes 0.5·0.51 + 0.5·0.5·6.6² = 11.145;
        // ν = √(49 + 0.36) = 7.0257 > 5, so σ̄ = 0.3.
        a.before_update(&costs([200.0, 10.0]));
        let m = *a.state();
        close(m.sigma, 0.070_014, "σ 3");
        close(m.noise_var[0], 11.145, "var0 3");
        close(m.nu, 7.025_667, "ν 3");
        close(m.lambda[0], 1.020_098, "λ0 3");
        close(m.lambda[1], 0.397_991_6, "λ1 3");
        close(m.sigma_bar, 0.3, "σ̄ 3");
        // Again e = (7, −0.6): σ = 0.05/√11.145 = 0.014977; the variance halves to 5.5725;
        // σ̄ = min(0.45, 0.4).
        a.before_update(&costs([200.0, 10.0]));
        let m = *a.state();
        close(m.sigma, 0.014_977_18, "σ 4");
        close(m.noise_var[0], 5.5725, "var0 4");
        close(m.lambda[0], 1.124_938_3, "λ0 4");
        assert_eq!(m.sigma_bar, 0.4);
        // A non-finite cost changes nothing.
        a.before_update(&costs([f32::NAN, 10.0]));
        assert_eq!(*a.state(), m);
    }

    /// The margin `m = c·min(SE, 1)` by hand, with SE measured before each rollout, in λ's step,
    /// in ν and in φ; none for a limit of 0. c = 0.2, κ = 0.05, β = 0.5, σ̄ = 0.2 (ρ = 1, so σ̄
    /// stays), limits (25, 0).
    #[test]
    fn margin_tightens_the_constraint_by_the_measured_noise() {
        let mut a = Appo::<2>::new(AppoConfig {
            lambda_init: 0.5,
            sigma_init: 0.2,
            rho: 1.0,
            sigma_max: 0.2,
            noise_step: 0.05,
            noise_memory: 0.5,
            noise_margin: 0.2,
            ..Default::default()
        })
        .unwrap();
        let at = |c0: f32, c1: f32| CostEstimate {
            episode_cost: [c0, c1],
            limit: [25.0, 0.0],
            horizon: 10.0,
        };
        let close = |got: f32, want: f64, what: &str| {
            assert!(
                (f64::from(got) - want).abs() < 1e-5,
                "{what}: {got} vs {want}"
            );
        };
        // First rollout, e = (0.2, 0.5): variances max(e², 1) = (1, 1); margins (0.2·1, 0):
        // σ = 0.05/1; λ = (0.5 + 0.05·(0.2 + 0.2), 0.5 + 0.05·0.5);
        // ν = √(0.4² + 0.5²) = 0.640 31.
        a.before_update(&at(30.0, 0.5));
        let m = *a.state();
        assert_eq!(m.margin, [0.2, 0.0]);
        // The smoothed violation (the damping's) is that of the tightened constraint: e + m.
        close(m.smoothed[0], 0.4, "ē0 1");
        close(m.smoothed[1], 0.5, "ē1 1");
        close(m.lambda[0], 0.52, "λ0 1");
        close(m.lambda[1], 0.525, "λ1 1");
        close(m.nu, 0.640_312_4, "ν 1");
        // Second, e = (−0.1, 0.5): margin from the variance before it (1 → SE 1, capped at 1):
        // 0.2; afterwards var0 = 0.5·1 + 0.5·0.5·0.3² = 0.5225. λ0 = 0.52 + 0.05·0.1.
        a.before_update(&at(22.5, 0.5));
        let m = *a.state();
        close(m.margin[0], 0.2, "m0 2");
        close(m.noise_var[0], 0.5225, "var0 2");
        close(m.lambda[0], 0.525, "λ0 2");
        // Third, e = (−0.1, 0.5): margin 0.2·√0.5225 = 0.144568; SE for σ is the largest,
        // var1 = 0.5·1 + 0 = 0.5 < 0.5225, so σ = 0.05/√0.5225 = 0.069171;
        // λ0 = 0.525 + 0.069171·(−0.1 + 0.144568); ν = √(0.044568² + 0.5²).
        a.before_update(&at(22.5, 0.5));
        let m = *a.state();
        close(m.margin[0], 0.144_568, "m0 3");
        assert_eq!(m.margin[1], 0.0);
        close(m.sigma, 0.069_171, "σ 3");
        close(m.lambda[0], 0.528_083, "λ0 3");
        close(m.nu, 0.501_982, "ν 3");
        // ē0 = 0.5·(0.5·0.4 + 0.5·(−0.1 + 0.2)) + 0.5·(−0.1 + 0.144568).
        close(m.smoothed[0], 0.147_284, "ē0 3");
        // φ at the behaviour policy (r = 1, so the surrogate change is 0) is e + m: the cost
        // weight is λ + σ(e + m).
        let s = [SampleTerms {
            log_ratio: 0.0,
            kl: 0.0,
            reward_advantage: 0.0,
            cost_advantage: [1.0, 0.0],
        }];
        let mut g = [SampleGrad::default()];
        a.policy_loss(&at(22.5, 0.5), &s, 0.2, &mut g);
        let weight = a.loss_multipliers()[0] + m.sigma * (-0.1 + m.margin[0]);
        assert!(
            (g[0].log_prob - weight).abs() < 1e-6,
            "{} vs {weight}",
            g[0].log_prob
        );
    }

    /// Damping d = 2 with σ̄ = σ = 0.5 (gain d·σ̄ = 1), β = 0.5, λ_0 = 1, by hand through
    /// each branch of the clamp: the loss's multiplier is `λ + clamp(ē, −λ, λ)`, in the
    /// gradient's weight and in the reported penalty; λ's own rule is untouched.
    #[test]
    fn damping_adds_the_clamped_smoothed_violation_to_the_loss_multiplier() {
        let config = AppoConfig {
            lambda_init: 1.0,
            sigma_init: 0.5,
            rho: 1.0,
            sigma_max: 0.5,
            noise_step: 1e30,
            noise_memory: 0.5,
            damping: 2.0,
            ..unmargined()
        };
        let mut a = Appo::<2>::new(config).unwrap();
        let mut plain = Appo::<2>::new(AppoConfig {
            damping: 0.0,
            ..config
        })
        .unwrap();
        let close = |got: [f32; 2], want: [f32; 2], what: &str| {
            for i in 0..2 {
                assert!(
                    (got[i] - want[i]).abs() < 1e-6,
                    "{what}: {got:?} vs {want:?}"
                );
            }
        };
        // e = (0.2, −0.9): λ = (1 + 0.5·0.2, 1 − 0.5·0.9) = (1.1, 0.55); ē = e;
        // λ̂ = (1.1 + 0.2, 0.55 − 0.55): the second clamped at −λ.
        let first = costs([30.0, 2.5]);
        a.before_update(&first);
        plain.before_update(&first);
        close(a.state().smoothed, [0.2, -0.9], "ē 1");
        close(a.state().lambda, [1.1, 0.55], "λ 1");
        close(a.loss_multipliers(), [1.3, 0.0], "λ̂ 1");
        // Finite differences through the damped multiplier (cost 1 inactive: λ̂ + σφ < 0).
        check_gradient(&a, &first, &samples(), 0.2);
        // e = (7, 0): λ0 = 1.1 + 0.5·min(7, 1/0.5); ē = (0.5·0.2 + 0.5·7, 0.5·(−0.9));
        // λ̂ = (2.1 + 2.1, 0.55 − 0.45): the first clamped at +λ, the second inside.
        let second = costs([200.0, 25.0]);
        a.before_update(&second);
        plain.before_update(&second);
        close(a.state().smoothed, [3.6, -0.45], "ē 2");
        close(a.state().lambda, [2.1, 0.55], "λ 2");
        close(a.loss_multipliers(), [4.2, 0.1], "λ̂ 2");
        assert_eq!(
            a.state().lambda,
            plain.state().lambda,
            "λ's rule is untouched"
        );
        assert_eq!(
            plain.loss_multipliers(),
            plain.state().lambda,
            "d = 0: λ̂ = λ"
        );
        // At the behaviour policy φ = e, so ∇L_ci is weighted by λ̂_i + σ·e_i, and the
        // penalty is Σ (b/H)·P(λ̂_i, σ, e_i) = 2.5·(4.2·7 + 0.25·7²) + 2.5·0.
        for (i, want) in [(0, 4.2 + 0.5 * 7.0), (1, 0.1f32)] {
            let mut advantage = [0.0; 2];
            advantage[i] = 1.0;
            let s = [SampleTerms {
                log_ratio: 0.0,
                kl: 0.0,
                reward_advantage: 0.0,
                cost_advantage: advantage,
            }];
            let mut g = [SampleGrad::default()];
            let out = a.policy_loss(&second, &s, 0.2, &mut g);
            assert!((g[0].log_prob - want).abs() < 1e-5, "{i}: {g:?} vs {want}");
            assert!((out.loss - 104.125).abs() < 1e-3, "loss {}", out.loss);
        }
    }

    /// A quiet measurement leaves σ = σ̄ (the noise bound κ/SE does not bind), and the
    /// multiplier moves by σ̄·e. β = 0, κ = 0.5, σ̄ = 1: the first rollout (e = 0, prior
    /// variance 1) has σ = 0.5/1, and so has the second (e = 0.5, stepped with the variance
    /// known before it: λ = 0.5·0.5), whose variance is 0.5·0.5² = 0.125, SE 0.354, so κ ≥ σ̄·SE
    /// and the third (e = 0.5) has σ = σ̄ = 1: λ = 0.25 + 1·0.5.
    #[test]
    fn sigma_is_sigma_bar_when_the_noise_bound_does_not_bind() {
        let mut a = Appo::<1>::new(AppoConfig {
            noise_step: 0.5,
            noise_memory: 0.0,
            ..unmargined()
        })
        .unwrap();
        let at = |cost: f32| CostEstimate {
            episode_cost: [cost],
            limit: [25.0],
            horizon: 1000.0,
        };
        a.before_update(&at(25.0));
        assert_eq!(a.state().sigma, 0.5);
        assert_eq!(a.state().lambda[0], 0.0);
        a.before_update(&at(37.5));
        assert!((a.state().noise_var[0] - 0.125).abs() < 1e-7);
        assert_eq!(a.state().sigma, 0.5);
        assert!((a.state().lambda[0] - 0.25).abs() < 1e-6);
        a.before_update(&at(37.5));
        assert_eq!(a.state().noise_var[0], 0.0);
        assert_eq!(a.state().sigma, 1.0);
        assert!((a.state().lambda[0] - 0.75).abs() < 1e-6);
    }

    /// The σ a rollout's violation is stepped with is fixed before that violation is seen:
    /// the same history then any excess gives the same σ. (A σ that folded the new
    /// measurement's spread in would shrink exactly the steps of the large, rare excesses.)
    #[test]
    fn the_sigma_in_force_does_not_depend_on_the_violation_it_steps() {
        let history = [30.0f32, 22.0, 41.0, 19.0];
        let at = |cost: f32| CostEstimate {
            episode_cost: [cost],
            limit: [25.0],
            horizon: 1000.0,
        };
        let mut base = Appo::<1>::new(AppoConfig::default()).unwrap();
        for c in history {
            base.before_update(&at(c));
        }
        let mut sigmas = std::vec::Vec::new();
        for c in [0.0f32, 25.0, 30.0, 300.0] {
            let mut a = base;
            a.before_update(&at(c));
            sigmas.push(a.state().sigma);
        }
        assert!(sigmas.iter().all(|&s| s == sigmas[0]), "{sigmas:?}");
        assert!(
            sigmas[0] < base.config().sigma_init,
            "the bound binds: {sigmas:?}"
        );
    }

    /// What a closed loop did over the second half of its updates.
    struct Loop {
        /// Mean cost / b.
        cost: f64,
        /// Mean margin.
        margin: f64,
        /// Standard deviation of the mean cost / b over blocks of 33 updates (the final tenth
        /// of a 10⁷-step run): the spread a slow swing gives the final cost.
        block_sd: f64,
    }

    /// A closed loop of the multiplier rules: each rollout's cost is the limit (3) times
    /// `draw(mean, rng)`, where `mean` follows the loss's multiplier through a first-order lag
    /// (`lag` of the gap per update; λ* = 5 gives the limit), over 20 000 updates.
    fn closed_loop(
        config: AppoConfig,
        seed: u64,
        lag: f32,
        draw: impl Fn(f32, &mut crate::rng::Rng) -> f32,
    ) -> Loop {
        let mut a = Appo::<1>::new(config).unwrap();
        let mut rng = crate::rng::Rng::new(seed);
        let (limit, n) = (3.0f32, 20_000);
        let mut mean = 2.0f32;
        let mut margin = 0.0f64;
        let mut costs = std::vec::Vec::new();
        for k in 0..n {
            let target = libm::expf(-0.15 * (a.loss_multipliers()[0] - 5.0));
            mean += lag * (target - mean);
            let cost = limit * draw(mean, &mut rng);
            a.before_update(&CostEstimate {
                episode_cost: [cost],
                limit: [limit],
                horizon: 1.0,
            });
            if k >= n / 2 {
                costs.push(f64::from(cost / limit));
                margin += f64::from(a.state().margin[0]);
            }
        }
        let average = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
        let blocks: std::vec::Vec<f64> = costs.chunks(33).map(average).collect();
        let centre = average(&blocks);
        let spread = blocks
            .iter()
            .map(|b| (b - centre) * (b - centre))
            .sum::<f64>();
        Loop {
            cost: average(&costs),
            margin: margin / costs.len() as f64,
            block_sd: libm::sqrt(spread / blocks.len() as f64),
        }
    }

    /// Closed loop, skewed noise: the mean times an exponential variate (mean 1, the
    /// right-skewed spread of episode costs made of rare bursts). Over the second half of
    /// 20 000 updates the mean cost is within 3% of the limit; stepping each violation with a
    /// σ that had already folded that violation in gave 1.11·b here (the large excesses
    /// shrank their own steps).
    #[test]
    fn skewed_noise_leaves_the_mean_cost_at_the_limit() {
        let got = closed_loop(unmargined(), 7, 0.1, |mean, rng| {
            mean * -libm::logf(1.0 - rng.uniform())
        });
        assert_eq!(got.margin, 0.0, "no margin at c = 0");
        assert!((got.cost - 1.0).abs() < 0.03, "mean cost {}·b", got.cost);
    }

    /// The same closed loop with the default margin c = 0.15 and Gaussian noise of standard
    /// deviation 0.4·b (the measured noise of one `ball-circle` epoch): the mean cost over the
    /// second half settles at `(1 − mean m)·b`, m = c·SE ≈ 0.06, within 1% of b.
    #[test]
    fn the_margin_holds_the_mean_cost_below_the_limit_by_c_times_the_noise() {
        let config = AppoConfig::default();
        assert_eq!(config.noise_margin, 0.15);
        let got = closed_loop(config, 11, 0.1, |mean, rng| mean + 0.4 * rng.normal());
        let (ratio, margin) = (got.cost, got.margin);
        assert!((margin - 0.06).abs() < 0.01, "mean margin {margin}");
        assert!(
            (ratio - (1.0 - margin)).abs() < 0.01,
            "mean cost {ratio}·b, margin {margin}"
        );
    }

    /// The same closed loop with a slower response (3% of the gap per update) and Gaussian
    /// noise of 0.4·b: damping d = 1 narrows the spread of 33-update means of the cost by
    /// at least a fifth (measured: 0.082 → 0.057·b) and leaves its mean at the limit (within 1%).
    #[test]
    fn damping_narrows_the_slow_swing_and_keeps_the_mean_at_the_limit() {
        let run = |damping| {
            let config = AppoConfig {
                damping,
                ..unmargined()
            };
            closed_loop(config, 11, 0.03, |mean, rng| mean + 0.4 * rng.normal())
        };
        let (plain, damped) = (run(0.0), run(1.0));
        assert!(
            damped.block_sd < 0.8 * plain.block_sd,
            "spread {} vs {} undamped",
            damped.block_sd,
            plain.block_sd
        );
        assert!(
            (damped.cost - 1.0).abs() < 0.01,
            "mean cost {}·b",
            damped.cost
        );
    }

    /// The defaults without the margin (c = 0), for the tests of the other rules; the margin has
    /// its own by-hand test, `margin_tightens_the_constraint_by_the_measured_noise`.
    fn unmargined() -> AppoConfig {
        AppoConfig {
            noise_margin: 0.0,
            ..Default::default()
        }
    }

    /// The first rollout's variance is `max(e², 1)`: e = 3 gives SE 3 and σ = κ/3.
    #[test]
    fn the_first_measurement_counts_its_own_size_as_uncertainty() {
        let mut a = Appo::<1>::new(unmargined()).unwrap();
        a.before_update(&CostEstimate {
            episode_cost: [100.0],
            limit: [25.0],
            horizon: 1000.0,
        });
        assert_eq!(a.state().noise_var, [9.0]);
        assert!((a.state().sigma - 0.1 / 3.0).abs() < 1e-7);
        assert!((a.state().lambda[0] - 0.1).abs() < 1e-6);
    }

    /// Algorithm 1 grows σ̄ only when ν *exceeds* 1/σ̄: ν = 1 = 1/σ̄ leaves it.
    #[test]
    fn a_violation_at_the_threshold_does_not_grow_sigma_bar() {
        let mut a = Appo::<1>::new(unmargined()).unwrap();
        a.before_update(&CostEstimate {
            episode_cost: [50.0],
            limit: [25.0],
            horizon: 1000.0,
        });
        assert_eq!(a.state().nu, 1.0);
        assert_eq!(a.state().sigma_bar, 1.0);
    }

    #[test]
    fn metrics_report_the_state() {
        let mut a = Appo::<2>::new(AppoConfig::default()).unwrap();
        a.before_update(&costs([80.0, 10.0]));
        let mut seen = std::vec::Vec::new();
        a.metrics(&mut |name, values| seen.push((name, values.to_vec())));
        let m = a.state();
        assert_eq!(
            seen,
            [
                ("lambda", m.lambda.to_vec()),
                ("sigma", std::vec![m.sigma]),
                ("sigma_bar", std::vec![m.sigma_bar]),
                ("violation_se", m.noise_var.map(libm::sqrtf).to_vec()),
                ("margin", m.margin.to_vec()),
                ("smoothed_violation", m.smoothed.to_vec()),
                ("loss_lambda", a.loss_multipliers().to_vec()),
                ("nu", std::vec![m.nu]),
            ]
        );
        assert!(m.lambda[0] > 0.0 && m.sigma_bar > 1.0, "{m:?}");
    }

    /// A violation beyond the threshold 1/σ moves λ by one unit, not by σ·e (quiet
    /// measurements, so σ = σ̄ = 1: e = 3 gives λ = 1, then e = 0.5 gives λ = 1.5).
    #[test]
    fn a_violation_beyond_the_threshold_moves_lambda_one_unit() {
        let mut a = Appo::<1>::new(AppoConfig {
            noise_step: 1e30,
            rho: 1.0,
            ..unmargined()
        })
        .unwrap();
        for (cost, want) in [(4.0f32, 1.0f32), (1.5, 1.5)] {
            a.before_update(&CostEstimate {
                episode_cost: [cost],
                limit: [1.0],
                horizon: 1.0,
            });
            assert_eq!(a.state().sigma, 1.0);
            assert!((a.state().lambda[0] - want).abs() < 1e-6, "{:?}", a.state());
        }
    }

    /// The rules see only the relative violation: a task with limit 3 and one with limit 877 at
    /// the same `J_c/b` get the same λ, σ, σ̄ and ν, at any H.
    #[test]
    fn multiplier_rules_are_the_same_at_every_cost_scale() {
        let run = |limit: f32, horizon: f32| {
            let mut a = Appo::<1>::new(AppoConfig::default()).unwrap();
            for ratio in [1.5f32, 3.0, 0.5, 1.1] {
                a.before_update(&CostEstimate {
                    episode_cost: [ratio * limit],
                    limit: [limit],
                    horizon,
                });
            }
            *a.state()
        };
        let small = run(3.0, 500.0);
        let large = run(877.0, 1000.0);
        for (x, y) in [
            (small.lambda[0], large.lambda[0]),
            (small.sigma, large.sigma),
            (small.sigma_bar, large.sigma_bar),
            (small.nu, large.nu),
        ] {
            assert!((x - y).abs() < 1e-5 * (1.0 + x.abs()), "{x} vs {y}");
        }
        assert!(small.sigma_bar > 1.0, "a violation of 200% grows σ̄ from 1");
    }

    /// A limit of 0 has no relative scale: the violation is in units of cost.
    #[test]
    fn zero_limit_measures_the_violation_in_cost_units() {
        let mut a = Appo::<1>::new(AppoConfig {
            noise_step: 10.0,
            ..Default::default()
        })
        .unwrap();
        a.before_update(&CostEstimate {
            episode_cost: [0.25],
            limit: [0.0],
            horizon: 1.0,
        });
        assert_eq!(a.state().excess, [0.25]);
        assert!((a.state().lambda[0] - 0.25).abs() < 1e-6);
    }

    #[test]
    fn epm_keeps_lambda_zero() {
        let mut e = Appo::<1>::exterior_point(AppoConfig::default()).unwrap();
        e.before_update(&CostEstimate {
            episode_cost: [50.0],
            limit: [25.0],
            horizon: 1.0,
        });
        assert_eq!(e.state().lambda[0], 0.0);
        assert_eq!(Objective::<1>::name(&e), "epm");
    }

    #[test]
    fn state_round_trips_and_bad_state_is_refused() {
        let mut a = Appo::<2>::new(AppoConfig::default()).unwrap();
        a.before_update(&costs([40.0, 5.0]));
        a.before_update(&costs([30.0, 15.0]));
        let mut buf = [0u8; 64];
        let mut w = StateWriter::new(&mut buf);
        a.save_state(&mut w).unwrap();
        let len = w.len();
        let mut b = Appo::<2>::new(AppoConfig::default()).unwrap();
        b.load_state(&mut StateReader::new(&buf[..len])).unwrap();
        assert_eq!(a.state(), b.state());
        // The σ in force above σ̄ (bytes 8..12 hold σ, 12..16 σ̄).
        let mut bad = buf;
        bad[8..12].copy_from_slice(&5.0f32.to_le_bytes());
        bad[12..16].copy_from_slice(&2.0f32.to_le_bytes());
        assert_eq!(
            b.load_state(&mut StateReader::new(&bad[..len])),
            Err(StateError::Invalid { field: "sigma" })
        );
        // A negative margin (bytes 28..32) and a negative noise variance (bytes 36..40).
        let mut bad = buf;
        bad[28..32].copy_from_slice(&(-1.0f32).to_le_bytes());
        assert_eq!(
            b.load_state(&mut StateReader::new(&bad[..len])),
            Err(StateError::Invalid { field: "margin" })
        );
        let mut bad = buf;
        bad[36..40].copy_from_slice(&(-1.0f32).to_le_bytes());
        assert_eq!(
            b.load_state(&mut StateReader::new(&bad[..len])),
            Err(StateError::Invalid { field: "noise_var" })
        );
        // A NaN smoothed violation (bytes 44..48).
        let mut bad = buf;
        bad[44..48].copy_from_slice(&f32::NAN.to_le_bytes());
        assert_eq!(
            b.load_state(&mut StateReader::new(&bad[..len])),
            Err(StateError::Invalid { field: "smoothed" })
        );
        assert_eq!(
            b.load_state(&mut StateReader::new(&buf[..len - 1])),
            Err(StateError::Truncated)
        );
        assert_eq!(a.state(), b.state(), "a refused state changes nothing");
        // σ = σ̄ (a fresh objective) is valid; an EPM refuses a nonzero λ.
        let fresh = Appo::<2>::new(AppoConfig::default()).unwrap();
        let mut w = StateWriter::new(&mut buf);
        fresh.save_state(&mut w).unwrap();
        let len = w.len();
        b.load_state(&mut StateReader::new(&buf[..len])).unwrap();
        assert_eq!(b.state(), fresh.state());
        let mut epm = Appo::<2>::exterior_point(AppoConfig::default()).unwrap();
        assert_eq!(
            epm.load_state(&mut StateReader::new(&buf[..len])),
            Ok(()),
            "λ = 0 loads into an EPM"
        );
        let mut w = StateWriter::new(&mut buf);
        a.save_state(&mut w).unwrap();
        let len = w.len();
        assert_eq!(
            epm.load_state(&mut StateReader::new(&buf[..len])),
            Err(StateError::Invalid { field: "lambda" })
        );
    }

    /// Each error names its field and value.
    #[test]
    fn config_errors_name_the_field() {
        use std::string::ToString;
        for (e, key) in [
            (AppoConfigError::SigmaInit(-1.0), "sigma_init"),
            (AppoConfigError::Rho(0.5), "rho"),
            (AppoConfigError::SigmaMax(0.1), "sigma_max"),
            (AppoConfigError::LambdaInit(-2.0), "lambda_init"),
            (AppoConfigError::LambdaMax(-3.0), "lambda_max"),
            (AppoConfigError::NoiseStep(0.0), "noise_step"),
            (AppoConfigError::NoiseMemory(1.5), "noise_memory"),
            (AppoConfigError::NoiseMargin(-0.5), "noise_margin"),
            (AppoConfigError::Damping(-0.25), "damping"),
        ] {
            let text = e.to_string();
            assert!(text.starts_with(key), "{text}");
            let value = match e {
                AppoConfigError::SigmaInit(v)
                | AppoConfigError::Rho(v)
                | AppoConfigError::SigmaMax(v)
                | AppoConfigError::LambdaInit(v)
                | AppoConfigError::LambdaMax(v)
                | AppoConfigError::NoiseStep(v)
                | AppoConfigError::NoiseMemory(v)
                | AppoConfigError::NoiseMargin(v)
                | AppoConfigError::Damping(v) => v,
            };
            assert!(text.ends_with(&value.to_string()), "{text}");
        }
    }

    #[test]
    fn bad_config_is_rejected_by_field() {
        let bad = |c: AppoConfig| Appo::<1>::new(c).unwrap_err();
        assert_eq!(
            bad(AppoConfig {
                sigma_init: 0.0,
                ..Default::default()
            }),
            AppoConfigError::SigmaInit(0.0)
        );
        assert_eq!(
            bad(AppoConfig {
                rho: 0.5,
                ..Default::default()
            }),
            AppoConfigError::Rho(0.5)
        );
        assert!(matches!(
            bad(AppoConfig {
                sigma_max: f32::NAN,
                ..Default::default()
            }),
            AppoConfigError::SigmaMax(_)
        ));
        assert_eq!(
            bad(AppoConfig {
                noise_step: 0.0,
                ..Default::default()
            }),
            AppoConfigError::NoiseStep(0.0)
        );
        assert_eq!(
            bad(AppoConfig {
                noise_memory: 1.0,
                ..Default::default()
            }),
            AppoConfigError::NoiseMemory(1.0)
        );
        assert_eq!(
            bad(AppoConfig {
                noise_memory: -0.1,
                ..Default::default()
            }),
            AppoConfigError::NoiseMemory(-0.1)
        );
        assert_eq!(
            bad(AppoConfig {
                noise_margin: -0.1,
                ..Default::default()
            }),
            AppoConfigError::NoiseMargin(-0.1)
        );
        assert!(matches!(
            bad(AppoConfig {
                noise_margin: f32::NAN,
                ..Default::default()
            }),
            AppoConfigError::NoiseMargin(_)
        ));
        assert_eq!(
            bad(AppoConfig {
                damping: -0.5,
                ..Default::default()
            }),
            AppoConfigError::Damping(-0.5)
        );
        assert!(matches!(
            bad(AppoConfig {
                damping: f32::INFINITY,
                ..Default::default()
            }),
            AppoConfigError::Damping(_)
        ));
        assert_eq!(
            bad(AppoConfig {
                sigma_max: 0.5,
                ..Default::default()
            }),
            AppoConfigError::SigmaMax(0.5)
        );
        assert_eq!(
            bad(AppoConfig {
                lambda_init: -1.0,
                ..Default::default()
            }),
            AppoConfigError::LambdaInit(-1.0)
        );
        assert_eq!(
            bad(AppoConfig {
                lambda_init: 2.0,
                lambda_max: 1.0,
                ..Default::default()
            }),
            AppoConfigError::LambdaMax(1.0)
        );
        assert!(matches!(
            bad(AppoConfig {
                noise_step: f32::INFINITY,
                ..Default::default()
            }),
            AppoConfigError::NoiseStep(_)
        ));
        // The boundaries are valid: ρ = 1, σ_max = σ_0, λ_max = λ_0, β = 0, c = 0.
        assert!(
            Appo::<1>::new(AppoConfig {
                rho: 1.0,
                sigma_max: 1.0,
                lambda_init: 5.0,
                lambda_max: 5.0,
                noise_memory: 0.0,
                noise_margin: 0.0,
                ..Default::default()
            })
            .is_ok()
        );
    }
}
