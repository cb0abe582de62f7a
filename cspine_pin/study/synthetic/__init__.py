"""Synthetic subjects: the protocol of thesis §4.2.1 generated from a known muscle solution.

A :class:`SyntheticSubject` (percentile, sex, seed) produces what the collection of §4.2.1 produced
for one participant, in the files a user would bring:

* **posture trials** (:meth:`SyntheticSubject.trial`, :meth:`SyntheticSubject.protocol`): the 7
  postures of :data:`POSTURES` × the 4 helmet conditions of :data:`HELMETS` × repetitions; each
  trial rests in neutral, moves to the target by a minimum-jerk profile, holds it (15 s in the
  thesis), moves back and rests.  Motion capture at 50 Hz: the §4.2.1 markers with Gaussian
  noise (0.5 mm SD, :mod:`.markers`);
* **raw EMG** at 1,500 Hz on the 10 channels of §4.2.1 (:mod:`.emg`): band-limited noise whose
  amplitude follows each channel's true activation;
* **MVE trials** (:meth:`SyntheticSubject.mve`): maximal exertions in flexion, extension and
  lateral bending to either side, every channel maximal in at least one (:data:`MVE_EXERTIONS`);
  they set the scale of activation (:mod:`.exertions`);
* **MVC trials** (:meth:`SyntheticSubject.mvc`, §4.2.4): isometric exertions in the neutral
  posture against a load cell on the head (:data:`MVC_EXERTIONS`), the force in the skull frame.

The modules, one concern each: :mod:`.protocol` (postures, helmets, exertions, rates, profiles,
random streams), :mod:`.models` (a NeckModel and evaluator per helmet), :mod:`.truth` (the known
muscle solution, static optimisation with co-contraction floors: :class:`CoContraction`),
:mod:`.emg`, :mod:`.markers`, :mod:`.exertions` (MVE trials, MVC loads), :mod:`.trials` (what is
produced), :mod:`.subject` (the facade) and :mod:`.files` (:func:`write`: the trials as C3D or CSV
files with their manifests, through :mod:`cspine_pin.io`).  With the default floors the
neutral-posture channels of a 50th-percentile male sit at 1-3 % MVE, the range surface
recordings of this population show.

Determinism: every random draw comes from a ``numpy`` generator seeded by the subject's seed and
the identity of what is drawn (the subject's gains, one MVE exertion, one trial), so a trial is
bitwise the same whichever other trials are generated, and in whatever order.
"""

from .emg import CROSSTALK_NEIGHBOURS, EMG_BAND_HZ, band_limited_noise
from .files import FORMATS, write
from .protocol import HELMETS, MVC_EXERTIONS, MVE_EXERTIONS, POSTURES, minimum_jerk, plateau_profile
from .subject import SyntheticSubject
from .trials import SyntheticMve, SyntheticTrial
from .truth import CoContraction

__all__ = ["CROSSTALK_NEIGHBOURS", "CoContraction", "EMG_BAND_HZ", "FORMATS", "HELMETS", "MVC_EXERTIONS",
           "MVE_EXERTIONS", "POSTURES", "SyntheticMve", "SyntheticSubject", "SyntheticTrial", "band_limited_noise",
           "minimum_jerk", "plateau_profile", "write"]
