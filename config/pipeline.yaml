# Analysis parameters of the batch pipeline and of the node graph (loadcarriage_ros.core.pipeline).
# Paths are relative to this file. Every key can be overridden on the command line.
body:
  model: body_model.yaml   # anthropometric table (Table 1 of the paper by default)
  mass: null               # subject body mass, kg (required: from the bag, the CLI or here)
kinematics:
  cutoff_hz: 6.0           # 4th-order Butterworth low-pass cut-off (paper: 6 Hz)
  order: 4
  max_gap: 15              # longest gap filled, frames (paper: 15); longer gaps are flagged
  lag_frames: 12           # fixed lag of the streaming filter, frames (null = zero-phase batch)
  estimator: kalman        # streaming filter stage (core/estimators.py): kalman (fixed-lag RTS
                           #   smoother; chosen by leave-one-trial-out, README lag) | butterworth
                           #   | predictive (Butterworth + stride-matched extension)
  kalman_order: 4          # kalman: integrators per coordinate (3 const. acceleration, 4 jerk)
  kalman_noise_m: 0.0015   # kalman: marker noise RMS, m (start prior; gains follow cutoff_hz)
  predict_match_s: 0.25    # predictive: recent window matched against the stride before, s
  predict_min_stride_s: 0.8  # predictive: stride-time range searched for the match, s
  predict_max_stride_s: 1.6
  predict_max_rms_m: 0.02  # predictive: worse matches fall back to the odd reflection, m RMS
  end_pad_factor: 1        # butterworth, predictive: odd-reflection end pad = this x edge_frames;
                           #   2: backward transient 1e-4 (better at short lags; README lag)
gait:
  confirm_frames: 2        # frames after an extremum before a gait event is confirmed
  window_s: 1.0            # look-back window for the excursion test, s
  min_excursion: 0.1       # foot-to-pelvis excursion that makes an extremum an event, m
  hs_offset_s: 0.021       # shift of detected heel strikes, s: Zeni's heel strike is early; chosen
  to_offset_s: -0.003      #   by leave-one-trial-out on the trials with plates (docs/validation.md)
  predict_frames: 0        # > 0: predict each event up to this many frames ahead from the foot's
                           #   approach (contact known without the confirm_frames delay; 0 = off)
  ds_default_s: 0.12       # double-support duration assumed before one is measured, s
  ds_history: 3            # double supports averaged to predict the next one (streaming)
  cycle_foot: r            # gait cycles (for MEE) run heel strike to heel strike of this foot
pack:
  enabled: true
  model: pack.yaml         # suspension, mass, geometry, strap supports
  substeps: 4              # RK4 sub-steps per frame interval
  start: rest              # initial state: rest (u = u' = 0, the paper's) or static
inverse_dynamics:
  transfer: linear         # double-support split: linear (2005) or smooth (Ren 2008, as published)
  r_to: 0.29               # trailing foot's Fx/Fy at toe-off (transfer rule; leave-one-trial-out)
  cop_rule: cop            # centre-of-pressure transfer reading: cop or moment
screening:                 # raw-frame jump screen (marker swaps), before filtering
  enabled: true
  length_tol_frac: 0.15    # a segment whose length departs from its recent median by more ...
  length_tol_m: 0.03       # ... than max(15 %, 3 cm) is treated as unseen in that frame
  max_speed: 12.0          # an endpoint moving faster than this (m/s) is treated as unseen
  max_omega: 40.0          # a segment turning faster than this (rad/s) is treated as unseen
