"""De-identification by HIPAA Safe Harbor (45 CFR 164.514(b)(2)): the 18 identifier classes.

| class (b)(2)(i)            | what we do                                                            |
|----------------------------|-----------------------------------------------------------------------|
| A names                    | dropped; known names (patient, staff, clinic) scrubbed from free text |
| B geography below state    | street, city dropped; ZIP cut to 3 digits, "000" where the 3-digit    |
|                            | area has 20,000 people or fewer (`RESTRICTED_ZIP3`)                    |
| C dates                    | year only; ages over 89 become "90+" and lose their birth year        |
| D-F phone, fax, e-mail     | dropped; scrubbed from free text                                      |
| G-K SSN, MRN, health plan, | dropped; scrubbed from free text (known values, then patterns: any    |
|     account, licence       | digit run of 6+, any letter-digit code of 5+ characters)              |
| L-M vehicle, device serial | scrubbed (the same code patterns); recording metadata kept by allow-list |
| N-O URLs, IP addresses     | scrubbed from free text                                               |
| P-Q biometrics, face images| image, video, audio and biometric channels are not exported; image,   |
|                            | video and audio file names are scrubbed from free text                |
| R any other unique code    | patient and session codes are new, random and local to each export    |

Free-text scrubbing is pattern-based: it removes every identifier the clinic recorded for the
patient, and anything shaped like one; it cannot promise to catch an unrecorded name in prose,
which is why the patient's own record supplies the names to remove.
"""

from __future__ import annotations

import re
from typing import Any, Iterable

# 3-digit ZIP areas with 20,000 or fewer people (US Census 2000, as listed by HHS guidance)
RESTRICTED_ZIP3 = frozenset({"036", "059", "063", "102", "203", "556", "692", "790", "821", "823", "830",
                             "831", "878", "879", "884", "890", "893"})
IDENTIFIER_CLASSES = ("names", "geographic subdivisions smaller than a state", "dates (except year)",
                      "telephone numbers", "fax numbers", "e-mail addresses", "social security numbers",
                      "medical record numbers", "health plan beneficiary numbers", "account numbers",
                      "certificate/licence numbers", "vehicle identifiers and serial numbers, licence plates",
                      "device identifiers and serial numbers", "URLs", "IP addresses", "biometric identifiers",
                      "full-face photographs and comparable images", "any other unique identifying code")
# signal channels that could carry biometrics or images of a person: never exported
BIOMETRIC_CHANNEL = re.compile(r"image|camera|video|face|photo|audio|voice|fingerprint|iris|retina|biometric",
                               re.IGNORECASE)
# words in a metadata key that mark its value as identifying a person, place, device or date
IDENTIFYING_KEY_WORDS = frozenset({"name", "serial", "sn", "host", "hostname", "ip", "url", "uri", "email", "phone",
                                   "fax", "address", "street", "city", "zip", "operator", "therapist", "patient",
                                   "mac", "user", "username", "author", "path", "folder", "file", "date", "birth",
                                   "dob", "mrn", "ssn", "started", "ended", "timestamp", "notes", "comment"})

_PATTERNS = [
    ("email", re.compile(r"[\w.+-]+@[\w-]+(\.[\w-]+)+")),
    ("url", re.compile(r"\b(?:https?|ftp)://\S+|\bwww\.\S+", re.IGNORECASE)),
    ("file", re.compile(r"[\w.-]+\.(?:png|jpe?g|gif|bmp|tiff?|heic|webp|mp4|mov|avi|mkv|wav|mp3|dcm)\b", re.IGNORECASE)),
    ("ip", re.compile(r"\b(?:\d{1,3}\.){3}\d{1,3}\b|\b(?:[0-9a-f]{1,4}:){2,7}[0-9a-f]{1,4}\b", re.IGNORECASE)),
    ("date", re.compile(r"\b\d{4}-\d{1,2}-\d{1,2}(?:[T ][\d:.]+(?:Z|[+-]\d{2}:?\d{2})?)?\b|\b\d{1,2}[/.-]\d{1,2}[/.-]\d{2,4}\b|"
                        r"\b(?:jan|feb|mar|apr|may|jun|jul|aug|sep|sept|oct|nov|dec)[a-z]*\.?\s+\d{1,2}(?:st|nd|rd|th)?,?"
                        r"(?:\s+\d{4})?\b|\b\d{1,2}(?:st|nd|rd|th)?\s+(?:jan|feb|mar|apr|may|jun|jul|aug|sep|sept|oct|nov|"
                        r"dec)[a-z]*\.?(?:,?\s+\d{4})?\b", re.IGNORECASE)),
    ("ssn", re.compile(r"\b\d{3}-\d{2}-\d{4}\b")),
    ("phone", re.compile(r"(?:\+?\d{1,3}[\s.-]?)?(?:\(\d{3}\)|\b\d{3})[\s.-]?\d{3}[\s.-]?\d{4}\b")),
    ("code", re.compile(r"\b(?=[\w-]*\d)(?=[\w-]*[a-z])[a-z0-9][\w-]{4,}\b", re.IGNORECASE)),
    ("number", re.compile(r"\b\d[\d\s-]{4,}\d\b")),
    ("zip", re.compile(r"\b\d{5}(?:-\d{4})?\b")),
    ("name", re.compile(r"\b(?i:mr|mrs|ms|miss|dr|prof)\.?\s+[A-Z][\w'-]+(?:\s+[A-Z][\w'-]+)?")),
]


def zip3(zip_code: str | None) -> str | None:
    if not zip_code:
        return None
    head = zip_code[:3]
    return "000" if head in RESTRICTED_ZIP3 else head


def _known_patterns(known: Iterable[str]) -> re.Pattern | None:
    words = set()
    for value in known:
        if not value:
            continue
        value = str(value).strip()
        if len(value) >= 2:
            words.add(value)
        words.update(part for part in re.split(r"[\s,]+", value) if len(part) >= 3 and not part.isdigit())
    if not words:
        return None
    alternatives = "|".join(re.escape(w) for w in sorted(words, key=len, reverse=True))
    return re.compile(rf"(?<!\w)(?:{alternatives})(?!\w)", re.IGNORECASE)


class Scrubber:
    """Removes known identifiers, then anything shaped like an identifier, from free text."""

    def __init__(self, known: Iterable[str] = ()):
        self._known = _known_patterns(known)

    def text(self, text: str) -> str:
        if self._known is not None:
            text = self._known.sub("[redacted]", text)
        for label, pattern in _PATTERNS:
            text = pattern.sub(f"[{label}]", text)
        return text

    def value(self, value: Any) -> Any:
        """A JSON value with every string scrubbed and every identifying key dropped."""
        if isinstance(value, str):
            return self.text(value)
        if isinstance(value, dict):
            return {k: self.value(v) for k, v in value.items() if not identifying_key(str(k))}
        if isinstance(value, list):
            return [self.value(v) for v in value]
        return value


def identifying_key(key: str) -> bool:
    words = re.sub(r"([a-z])([A-Z])", r"\1_\2", key).lower()
    return any(word in IDENTIFYING_KEY_WORDS for word in re.split(r"[^a-z0-9]+", words))


def exportable_signal(name: str) -> bool:
    return not BIOMETRIC_CHANNEL.search(name)
