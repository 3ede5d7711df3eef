"""spinestudy: which spine strategies do people find natural?"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("spinestudy")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0"
