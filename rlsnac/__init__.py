"""rlsnac: RLS-based natural actor-critic (Park, Kim & Kang 2005) on a crawling two-link arm."""

from rlsnac.envs import make_env

__all__ = ["make_env"]
__version__ = "0.1.0"
