"""layoutopt: designs asymmetric marker layouts on a body and writes them for the suit maker.

Start reading at :mod:`layoutopt.design` (the design problem on a body and the
layout it produces) and :mod:`layoutopt.optimize` (the nlopt multi-start). Where
markers may go is :mod:`layoutopt.surface` (skin charts) and
:mod:`layoutopt.regions`; what makes shapes distinct is :mod:`layoutopt.margins`
and :mod:`layoutopt.objective`. A layout is the YAML of
:mod:`layoutopt.layout_file`; :mod:`layoutopt.scoring` scores it by simulated
labeling, :mod:`layoutopt.sheet` prints the placement sheet, :mod:`layoutopt.viz`
and :mod:`layoutopt.plots` draw. :mod:`layoutopt.layout_check`
checks a layout's margins. :mod:`layoutopt.cli` is the ``layoutopt`` command
(one module per subcommand in :mod:`layoutopt.commands`); every error derives
from :class:`layoutopt.errors.LayoutoptError`. The top layer: imports
``labeler`` and ``body_models``.
"""
