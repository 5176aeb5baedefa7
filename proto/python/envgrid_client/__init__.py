"""envgrid's Python client: every operation of proto/openapi.yaml (Api), and submit / wait / download
for pipelines and the Blender add-on (Client). Standard library only."""
from .api import OPERATIONS, Api, ApiError
from .bundle import BundleError, referenced_files, scene_bundle, sha256_file
from .client import Client, JobFailed, progress_fraction

__all__ = ["OPERATIONS", "Api", "ApiError", "BundleError", "Client", "JobFailed", "progress_fraction",
           "referenced_files", "scene_bundle", "sha256_file"]
__version__ = "0.1.0"
