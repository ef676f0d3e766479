"""Signed interaction bundles: the exchange format of the interaction library (thesis 8.2.6).

A bundle is a zip (stored, not compressed: signals compress poorly and speed matters):
- payload.json: the task (hash, name, version, scrubbed document), the lfd model document, the
  patient descriptors, and one record per de-identified demonstration (signal file, vector);
- demonstrations/N.npz: the demonstration's signals, times relative to its start;
- manifest.json: format, schema version and the SHA-256 of every other member;
- signature.json: Ed25519 signature of manifest.json and the signer's public key.
The entry id is the SHA-256 of manifest.json. Reading verifies the signature, every member's hash,
that no member was added, and that the schema is one this software knows.
"""

from __future__ import annotations

import base64
import hashlib
import io
import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from studio.clinic.errors import ClinicError

FORMAT = "rehab-studio.interaction-bundle"
SCHEMA = 1
MANIFEST, SIGNATURE, PAYLOAD = "manifest.json", "signature.json", "payload.json"
MAX_BUNDLE_BYTES = 2 * 1024 ** 3


def default_key_path() -> Path:
    return Path(os.environ.get("REHAB_STUDIO_KEY") or Path.home() / ".rehab-studio" / "clinic_ed25519.pem")


def load_or_create_key(path: str | Path | None = None) -> Ed25519PrivateKey:
    """The clinic's signing key (PEM, PKCS#8), created with mode 0600 on first use."""
    path = Path(path) if path else default_key_path()
    if path.exists():
        try:
            key = serialization.load_pem_private_key(path.read_bytes(), password=None)
        except (ValueError, TypeError) as exc:
            raise ClinicError(f"--key: {path} is not a PEM private key ({exc})") from None
        if not isinstance(key, Ed25519PrivateKey):
            raise ClinicError(f"--key: {path} is not an Ed25519 key")
        return key
    key = Ed25519PrivateKey.generate()
    path.parent.mkdir(parents=True, exist_ok=True)
    pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                            serialization.NoEncryption())
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as stream:
        stream.write(pem)
    return key


def _raw_public(key: Ed25519PublicKey) -> bytes:
    return key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)


def fingerprint(public_raw: bytes) -> str:
    return "ed25519:" + hashlib.sha256(public_raw).hexdigest()[:32]


def _json(value) -> bytes:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False).encode("utf-8")


@dataclass(frozen=True)
class Bundle:
    entry_id: str
    origin: str  # signer's key fingerprint
    payload: dict
    files: dict[str, bytes]  # demonstration files by name
    data: bytes  # the bundle file itself


def build(payload: dict, files: dict[str, bytes], key: Ed25519PrivateKey) -> Bundle:
    """Sign and pack a payload and its member files."""
    members = {PAYLOAD: _json(payload), **files}
    manifest = _json({"format": FORMAT, "schema": SCHEMA,
                      "files": {name: hashlib.sha256(data).hexdigest() for name, data in members.items()}})
    public = _raw_public(key.public_key())
    signature = _json({"algorithm": "ed25519", "public_key": base64.b64encode(public).decode(),
                       "signature": base64.b64encode(key.sign(manifest)).decode()})
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as archive:
        archive.writestr(MANIFEST, manifest)
        archive.writestr(SIGNATURE, signature)
        for name, data in members.items():
            archive.writestr(name, data)
    return Bundle(hashlib.sha256(manifest).hexdigest(), fingerprint(public), payload, dict(files), buffer.getvalue())


def head(bundle: Bundle) -> bytes:
    """The bundle without its demonstration files: manifest, signature and payload, still verifiable
    (`read(..., partial=True)`); what importing a model needs, at a fraction of the size."""
    with zipfile.ZipFile(io.BytesIO(bundle.data)) as archive:
        members = {name: archive.read(name) for name in (MANIFEST, SIGNATURE, PAYLOAD)}
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as out:
        for name, data in members.items():
            out.writestr(name, data)
    return buffer.getvalue()


def read(data: bytes, source: str = "bundle", trusted: set[str] | None = None, partial: bool = False) -> Bundle:
    """Verify and unpack a bundle; any change after signing, or a newer schema, is refused.

    partial: accept signed members that are absent (a `head`); those present are still checked."""
    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
        members = {info.filename: archive.read(info) for info in archive.infolist()}
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError) as exc:
        raise ClinicError(f"{source}: not a bundle file (not a readable zip: {exc})") from None
    for name in (MANIFEST, SIGNATURE, PAYLOAD):
        if name not in members:
            raise ClinicError(f"{source}: {name} is missing (not a signed interaction bundle)")
    try:
        manifest = json.loads(members[MANIFEST])
        signature = json.loads(members[SIGNATURE])
        public = base64.b64decode(signature["public_key"], validate=True)
        value = base64.b64decode(signature["signature"], validate=True)
        Ed25519PublicKey.from_public_bytes(public).verify(value, members[MANIFEST])
    except InvalidSignature:
        raise ClinicError(f"{source}: bad signature: manifest.json was changed after signing, or signed "
                          f"with another key; the bundle is refused") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise ClinicError(f"{source}: signature.json is malformed ({type(exc).__name__}: {exc}); refused") from None
    if manifest.get("format") != FORMAT:
        raise ClinicError(f"{source}: manifest.json format must be {FORMAT!r}")
    schema = manifest.get("schema")
    if not isinstance(schema, int) or schema > SCHEMA:
        raise ClinicError(f"{source}: schema {schema!r} is newer than this software reads ({SCHEMA}); "
                          f"update rehab-studio to import it")
    listed = manifest.get("files", {})
    present = set(members) - {MANIFEST, SIGNATURE}
    if set(listed) != present and not (partial and present <= set(listed)):
        extra = sorted(present - set(listed)) or sorted(set(listed) - present)
        raise ClinicError(f"{source}: member {extra[0]} is not what was signed (added or removed); refused")
    for name, digest in listed.items():
        if name in members and hashlib.sha256(members[name]).hexdigest() != digest:
            raise ClinicError(f"{source}: {name} was changed after signing (hash mismatch); refused")
    origin = fingerprint(public)
    if trusted is not None and origin not in trusted:
        raise ClinicError(f"{source}: signed by {origin}, which is not among the trusted clinic keys; refused")
    payload = json.loads(members[PAYLOAD])
    files = {n: d for n, d in members.items() if n not in (MANIFEST, SIGNATURE, PAYLOAD)}
    return Bundle(hashlib.sha256(members[MANIFEST]).hexdigest(), origin, payload, files, data)


def read_file(path: str | Path, trusted: set[str] | None = None) -> Bundle:
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_BUNDLE_BYTES:
            raise ClinicError(f"{path}: {size} bytes is larger than a bundle may be ({MAX_BUNDLE_BYTES})")
        data = path.read_bytes()
    except FileNotFoundError:
        raise ClinicError(f"bundle: {path} does not exist") from None
    return read(data, str(path), trusted)
