"""Browser, operating system and device class from a User-Agent string (ua-parser), recorded at the screen check.

The User-Agent alone misses iPads in "desktop mode" (they say Macintosh), so
the screen check also sends the page's `(pointer: coarse)`: a touch-only
pointer on what claims to be a desktop is counted as a tablet.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import ua_parser

_BROWSERS = {
    "chrome": "chrome",
    "chromium": "chrome",
    "firefox": "firefox",
    "safari": "safari",
    "edge": "edge",
    "opera": "opera",
}
_MOBILE_OS = ("iOS", "Android", "Windows Phone", "BlackBerry OS", "KaiOS", "Firefox OS")


@dataclass(frozen=True)
class Device:
    browser: str  # chrome, firefox, safari, edge, opera, other
    os: str
    device_class: str  # desktop, tablet, mobile


@lru_cache(maxsize=4096)
def parse_user_agent(user_agent: str) -> Device:
    result = ua_parser.parse(user_agent[:1000])
    agent = (result.user_agent.family if result.user_agent else "").lower()
    browser = next((name for key, name in _BROWSERS.items() if key in agent), "other")
    os = result.os.family if result.os else "other"
    device, brand = (result.device.family, result.device.brand or "") if result.device else ("", "")
    if (
        device == "iPad"
        or "Tablet" in brand
        or device.startswith("Kindle")
        or (os == "Android" and "Mobile" not in user_agent)
    ):
        kind = "tablet"
    elif os in _MOBILE_OS or device in ("iPhone", "iPod") or "Mobi" in user_agent:
        kind = "mobile"
    else:
        kind = "desktop"
    return Device(browser, os, kind)


def device_class(user_agent: str, pointer_coarse: bool = False) -> str:
    kind = parse_user_agent(user_agent).device_class
    return "tablet" if kind == "desktop" and pointer_coarse else kind
