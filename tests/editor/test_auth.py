"""The token gate in front of viser: nothing reaches the editor without the printed token."""

import http.client

import pytest
import websockets.sync.client
from websockets.exceptions import InvalidStatus

from studio.editor.auth import TokenGate, cookie_name, is_loopback, new_token


@pytest.fixture(scope="module")
def gate():
    import viser

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    gate = TokenGate("127.0.0.1", 0, server.get_port(), new_token())
    gate.start()
    yield gate
    gate.stop()
    server.stop()


def _get(gate, target, headers=None):
    conn = http.client.HTTPConnection("127.0.0.1", gate.port, timeout=5)
    conn.request("GET", target, headers=headers or {})
    response = conn.getresponse()
    body = response.read()
    conn.close()
    return response, body


def test_page_refused_without_token(gate):
    response, body = _get(gate, "/")
    assert response.status == 401
    assert b"<html" not in body.lower()


def test_wrong_token_refused(gate):
    response, _ = _get(gate, "/?token=" + "x" * len(gate.token))
    assert response.status == 401
    response, _ = _get(gate, "/", {"Cookie": f"{cookie_name(gate.port)}=nope"})
    assert response.status == 401


def test_token_sets_cookie_and_cookie_opens_page(gate):
    response, _ = _get(gate, f"/?token={gate.token}&darkMode")
    assert response.status == 303
    assert response.getheader("Location") == "/?darkMode="
    cookie = response.getheader("Set-Cookie")
    assert cookie.startswith(f"{cookie_name(gate.port)}={gate.token};") and "HttpOnly" in cookie
    response, body = _get(gate, "/", {"Cookie": cookie.split(";")[0]})
    assert response.status == 200 and b"<html" in body.lower()


def test_websocket_needs_cookie(gate):
    url = f"ws://127.0.0.1:{gate.port}"
    import viser

    protocol = f"viser-v{viser.__version__}"
    with pytest.raises(InvalidStatus) as refused:
        websockets.sync.client.connect(url, subprotocols=[protocol], open_timeout=5)
    assert refused.value.response.status_code == 401
    with websockets.sync.client.connect(
            url, subprotocols=[protocol], open_timeout=5,
            additional_headers={"Cookie": f"{cookie_name(gate.port)}={gate.token}"}) as ws:
        assert ws.subprotocol == protocol
        assert ws.recv(timeout=5)  # viser starts streaming its scene state


def test_loopback_detection():
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.20") and not is_loopback("::")


def test_short_token_rejected():
    with pytest.raises(ValueError, match="token"):
        TokenGate("127.0.0.1", 0, 1, "short")
