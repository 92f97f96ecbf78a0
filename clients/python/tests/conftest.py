import os
import sys

# Make fake_server importable as a plain module.
sys.path.insert(0, os.path.dirname(__file__))
