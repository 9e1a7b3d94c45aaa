"""The closed anti-sway loop without rendering: reference controllers, the loop, its scores.

Not production sensor code: controllers live here, beside the harness that scores sensors by what
they do to the crane. Imports scenes and nothing else of harness.
"""
