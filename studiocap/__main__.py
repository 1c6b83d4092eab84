import sys

try:
    from .cli import main
except KeyboardInterrupt:  # Ctrl-C while Python loads studiocap: nothing was started
    print("studiocap: interrupted before the command started; nothing was written", file=sys.stderr)
    sys.exit(130)

sys.exit(main())
