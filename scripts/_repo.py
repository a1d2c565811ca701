"""The repository root, put on ``sys.path`` so that ``import deftnet_addon`` works from the
scripts (the package imports without Blender: its Blender layer loads only on register)."""
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)
