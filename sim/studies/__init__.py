"""Studies: sweeps of runs, each answering one question.

Each writes figures (PNG + SVG) and a JSON summary under ``results/studies/<name>/``. Run
them with ``pin-dem study NAME``:

- ``pressing`` (:mod:`.pressing`): which pressing force lambda_d keeps a one-sided contact
  under the paper's uncertainty and disturbance;
- ``attenuation`` (:mod:`.attenuation`, :mod:`.worst_case`): lower bounds on the L2 gain
  from the entering disturbance to (s~, u~) against gamma, from a sinusoid sweep and a
  searched worst input, over the weighting family, against the loop linearised along the
  reference;
- ``workspace`` (:mod:`.workspace`): the literal law's loop gains over start configurations;
- ``constraint`` (:mod:`.constraint`): a surface tilted and offset from the nominal one.
"""
