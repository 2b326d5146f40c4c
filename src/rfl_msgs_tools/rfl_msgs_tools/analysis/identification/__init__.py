"""State-space identification of the rotary flexible link from an input/output record.

Pure numerics (numpy/scipy): no ROS, no plotting. The caller extracts ``u`` (V) and
``y = [theta, alpha]`` (deg) sampled every ``dt`` seconds, e.g. from a bag, and calls
:func:`identify`.

Method, per model order ``n``
-----------------------------
1. **Split in time**: the first ``split`` fraction of the samples identifies, the rest validates.
2. **PO-MOESP subspace step** (Verhaegen & Dewilde 1992) on the identification part, with
   ``horizon`` past and future block rows. The lower-triangular factor L of the LQ
   decomposition of the stacked block-Hankel matrix ``[U_f; U_p; Y_p; Y_f]`` is computed in
   covariance form, ``L = chol(H H^T)``, with the small product (240 x 240 at horizon 40)
   accumulated over chunks of Hankel columns: memory stays at a few MB whatever the record
   length, and no SVD of an N-column matrix is taken. The SVD of the small block ``L32`` gives
   the extended observability matrix, hence ``(Ad, Cd)`` by shift invariance; ``Bd`` and the
   initial state follow by linear least squares with ``D = 0``. The factor is computed once
   and shared by all orders. Inputs and outputs are scaled to unit standard deviation for this
   step only.
3. **Output-error refinement**: the subspace model is brought to real modal form (1x1 blocks for
   real poles, 2x2 blocks ``[[sigma, omega], [-omega, sigma]]`` for complex pairs). The free
   parameters are the continuous-time poles (n numbers), ``C`` (2n numbers) and the initial
   state (n numbers, a nuisance parameter estimated jointly over the whole identification
   part; its starting value is the subspace step's); ``B`` is normalised to ``dt`` (first
   entry of each 2x2 block), which removes the modal similarity freedom, so the model itself
   has ``d = 3n`` free parameters,
   the dimension of the set of n-th order 1-input 2-output models with ``D = 0``. The free-run
   simulation error over the whole identification part is minimised with
   :func:`scipy.optimize.least_squares` (Levenberg-Marquardt, analytic Jacobian). Each output's
   residual is divided by its RMS (from the starting model, then once more from the refined
   one), an iteratively re-weighted approximation of the determinant criterion.
   Simulation runs one first-order recursion per mode through :func:`scipy.signal.lfilter`.
   The pole pattern (how many real poles, how many pairs) is fixed during one refinement; if
   the result sits on the real/complex boundary (a nearly real pair, or two real poles within a
   factor 1.5), the other pattern is refined as well and the lower ``det(E^T E)`` wins.
4. **Continuous time** follows the plant's integrator (:func:`discrete_to_continuous`): Euler,
   ``A_c = (A_d - I)/dt``, ``B_c = B_d/dt``; zero-order hold, ``A_c = logm(A_d)/dt``. So
   ``PlantModel.discrete()`` of the result gives back the identified discrete model exactly, and a
   model identified from the simulated plant has the plant's own poles.
5. **One-step-ahead predictor**: the innovation form ``x(k+1) = Ad x + Bd u + K (y - Cd x)``
   with the deterministic part fixed and the gain ``K`` (n x 2) fitted on the identification
   part by prediction-error minimisation (least squares on the weighted one-step prediction
   error, analytic Jacobian, from ``K = 0``; ``K = 0`` is kept unless a gain with a stable
   ``Ad - K Cd`` predicts better). For a plant with white measurement
   noise only, ``K`` comes out near zero and the one-step fit equals the free-run fit; an
   under-modelled order gets a large ``K``.

6. **Uncertainty** (selected order only, unless ``confidence=None``): the covariance of the
   refined parameters is the sandwich ``H^-1 S H^-1`` with ``H = J^T J`` from the
   refinement's Jacobian at the optimum and ``S`` the Newey-West (Bartlett) long-run variance
   of the per-sample scores ``J_k^T r_k`` (:mod:`.covariance`); the initial state is
   marginalised out. The delta method maps it to intervals of the flexible mode, the motor,
   the poles, the DC gains and the free-run fit (:mod:`.uncertainty`);
   :func:`~.profile.identified_profile` writes the model and its covariance as a plant profile.
   docs/identification.md has the formulas and the calibration.
7. **Sensors and actuator** (:func:`~.effects.record_effects`, :func:`~.effects.bag_effects`):
   noise and quantisation step per channel (:mod:`.sensors`), the input delay, the deadzone
   and the Coulomb friction (:mod:`.actuator`), each with its uncertainty or why the record
   does not allow it; their :meth:`~.effects.BagEffects.profile_sections` feed the profile.

Validation (fits)
-----------------
On the validation part, the initial state is the least-squares estimate over its **first second**
(``round(1/dt)`` samples) given the model; the free run is simulated from it, and the one-step
predictor starts from it. ``fit = 100 (1 - ||y - yhat|| / ||y - mean(y)||)`` per output over the
whole validation part.

Criteria
--------
From the free-run residual ``E`` (N x 2, deg) of the refined model on the **identification**
part, ``N`` its number of samples, ``d = 3 n``:
``V = det(E^T E / N)`` (deg^4, the determinant, not the mean), ``MSE = trace(E^T E) / N``
(deg^2, squared error summed over both outputs, averaged over samples),
``FPE = V (1 + d/N) / (1 - d/N)``, ``AIC = N log V + 2 d``, ``MDL = N log V + d log N``.

Order selection
---------------
The smallest order whose validation free-run fit is within ``0.5`` percentage point of the best
order's for theta and within ``1`` point of the best for alpha (bests taken separately over the
orders tried). If no order meets both, the MDL minimum. The reason string says which rule
decided and names the numbers; it also names the MDL minimum for comparison.

Modules
-------
:mod:`.subspace` (step 2), :mod:`.modal` and :mod:`.refine` (step 3), :mod:`.conversion`
(step 4), :mod:`.predictor` (step 5), :mod:`.covariance`, :mod:`.uncertainty` and
:mod:`.profile` (step 6), :mod:`.fit` (fits, criteria, order selection), :mod:`.result` (the
result types) and :mod:`.identify` (the entry point and its input checks).
"""

from __future__ import annotations

from rfl_msgs_tools.analysis.identification.conversion import discrete_to_continuous
from rfl_msgs_tools.analysis.identification.effects import BagEffects, bag_effects, record_effects
from rfl_msgs_tools.analysis.identification.errors import IdentificationError
from rfl_msgs_tools.analysis.identification.fit import FIT_TOLERANCE_PCT, fit_percent
from rfl_msgs_tools.analysis.identification.identify import DEFAULT_ORDERS, DEFAULT_SPLIT, identify
from rfl_msgs_tools.analysis.identification.result import IdentificationResult, OrderResult
from rfl_msgs_tools.analysis.identification.shapes import OUTPUT_NAMES
from rfl_msgs_tools.analysis.identification.uncertainty import (
    DEFAULT_CONFIDENCE,
    Interval,
    ModelUncertainty,
)

__all__ = [
    "BagEffects",
    "DEFAULT_CONFIDENCE",
    "DEFAULT_ORDERS",
    "DEFAULT_SPLIT",
    "FIT_TOLERANCE_PCT",
    "OUTPUT_NAMES",
    "IdentificationError",
    "IdentificationResult",
    "Interval",
    "ModelUncertainty",
    "OrderResult",
    "bag_effects",
    "discrete_to_continuous",
    "fit_percent",
    "identify",
    "record_effects",
]
