"""The closed anti-sway loop: reference controllers, the loop, its scores, and the sway
sensor in it.

Not production sensor code: controllers live here, beside the harness that scores sensors by what
they do to the crane. ``control``, ``run``, ``scores`` and ``sensitivity`` import scenes only;
``spec`` (the experiment's ``[loop]`` section), ``rendered`` (the module under test on rendered
frames), ``move`` (one experiment's move and its references), ``report`` (craneval loop's files)
and ``task`` (the sweep task) use the rest of the harness.
"""
