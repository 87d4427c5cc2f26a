"""Container health probe: exit 0 when the service answers 2xx on a path, 1 otherwise.

Slim Python images ship no curl, so the Dockerfile's ``HEALTHCHECK`` and the compose file run this
with the image's own interpreter (standard library only)::

    python /app/deploy/healthcheck.py /health    # liveness (the image's HEALTHCHECK)
    python /app/deploy/healthcheck.py /ready     # readiness

The service is looked for on ``http://127.0.0.1:$FDT_PORT`` (8000 when unset); ``--base-url``
points it elsewhere.
"""

from __future__ import annotations

import argparse
import http.client
import os
import sys
import urllib.error
import urllib.request
from collections.abc import Mapping, Sequence


def default_base_url(environ: Mapping[str, str] = os.environ) -> str:
    """The service's own address inside its container.

    >>> default_base_url({})
    'http://127.0.0.1:8000'
    >>> default_base_url({"FDT_PORT": "9000"})
    'http://127.0.0.1:9000'

    An empty ``FDT_PORT`` is unset, as the entrypoint takes it (it served on 8000 while the probe
    asked ``http://127.0.0.1:``, and the container never became healthy):

    >>> default_base_url({"FDT_PORT": ""})
    'http://127.0.0.1:8000'
    """
    return f"http://127.0.0.1:{environ.get('FDT_PORT') or '8000'}"


# No proxy, whatever HTTP_PROXY / http_proxy say: the probe asks the container's own service, and
# Docker's client "proxies" setting puts those variables into every container, where urlopen sent
# the probe for 127.0.0.1 to the proxy (the container never became healthy).
DIRECT = urllib.request.build_opener(urllib.request.ProxyHandler({}))


def probe(url: str, timeout: float) -> str | None:
    """None when ``url`` answers with a 2xx status, else the reason it is not healthy."""
    try:
        with DIRECT.open(url, timeout=timeout) as response:
            status = int(response.status)
    except urllib.error.HTTPError as error:
        return f"{url} answered {error.code}"
    except (urllib.error.URLError, OSError) as error:
        return f"{url} did not answer: {error}"
    except (http.client.InvalidURL, ValueError) as error:  # FDT_PORT=abc; an unclosed IPv6 bracket
        return f"{url} is not a valid address: {error}"
    if 200 <= status < 300:
        return None
    return f"{url} answered {status}"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("path", nargs="?", default="/health", help="path to probe (/health)")
    parser.add_argument("--base-url", default=None, help="default http://127.0.0.1:$FDT_PORT")
    parser.add_argument("--timeout", type=float, default=4.0, help="seconds (4)")
    args = parser.parse_args(argv)
    if not str(args.path).startswith("/"):
        parser.error(f"path {args.path!r} must start with '/'")
    base = (args.base_url or default_base_url()).rstrip("/")
    reason = probe(f"{base}{args.path}", args.timeout)
    if reason is not None:
        print(f"unhealthy: {reason}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
