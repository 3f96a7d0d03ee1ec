"""The operator console in the browser (``wander run console``).

It lives in wander.consoles rather than beside the services: it drives the terminal
consoles' own code (the confirmed e-stop of ``consoles.robot``, the tuning
console, the evaluation protocol), and the import-linter layers let only the
consoles layer import consoles; as a service it would sit below them.
"""
