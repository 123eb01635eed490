"""Shared definitions of wifi-nmpc: one exception base and parameter validation.

Pure Python: importing this package never imports rclpy or any message package.
"""

from wifi_nmpc_common.errors import ConfigError, WifiNmpcError

__all__ = ["ConfigError", "WifiNmpcError"]
