"""Which passwords an account may have: long enough, and not easy to guess (zxcvbn's strength estimate).

zxcvbn (Dropbox's estimator, the ``zxcvbn`` package) matches a password against lists of common passwords,
names and words, keyboard patterns, sequences, repeats and dates, and against words of the account itself (the
user name, the full name, the product), and scores how many guesses it would take: 0 (top-100 password) to 4
(more than 10¹⁰ guesses). NIST SP 800-63B asks for exactly this kind of blocklist check instead of composition
rules. Refusals say why and what would help, and never repeat the password.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from zxcvbn import zxcvbn

from backend.errors import WeakPassword

MAX_LENGTH = 256
_ESTIMATE_CHARS = 100  # zxcvbn's matching grows faster than linearly; 100 characters decide any score
_PRODUCT_WORDS = ("sonospine", "scoliosis", "ultrasound", "hospital", "clinic")


def _letters(text: str) -> str:
    """Letters and digits only, case-folded: ``Ward-Nurse`` and ``wardnurse`` are the same name."""
    return re.sub(r"[\W_]+", "", text.casefold())


@dataclass(frozen=True)
class PasswordPolicy:
    min_length: int = 12
    min_score: int = 3  # zxcvbn: 3 = "safely unguessable" (< 10¹⁰ guesses), 4 = "very unguessable"

    def check(self, password: str, *, username: str, full_name: str = "") -> None:
        """Raise ``WeakPassword`` naming the rule a password breaks; return quietly when it is acceptable."""
        if len(password) < self.min_length:
            raise WeakPassword(f"it has {len(password)} characters; use at least {self.min_length}")
        if len(password) > MAX_LENGTH:
            raise WeakPassword(f"it has {len(password)} characters; use at most {MAX_LENGTH}")
        words = [username, *re.split(r"[\s._@-]+", username), *full_name.split(), *_PRODUCT_WORDS]
        words = [w for w in words if len(w) >= 3]
        letters = _letters(password)
        if len(_letters(username)) >= 3 and _letters(username) in letters:
            raise WeakPassword("it contains the user name; choose one that does not")
        if len(_letters(full_name)) >= 5 and _letters(full_name) in letters:
            raise WeakPassword("it contains the account's full name; choose one that does not")
        result = zxcvbn(password[:_ESTIMATE_CHARS], user_inputs=words)
        score = int(result["score"])
        if score < self.min_score:
            feedback = result.get("feedback") or {}
            hints = [feedback.get("warning") or "", *(feedback.get("suggestions") or [])]
            advice = " ".join(h.strip().rstrip(".") + "." for h in hints if h and h.strip())
            raise WeakPassword(
                f"it is too easy to guess (strength {score} of 4; at least {self.min_score} is required). "
                + (advice or "Use a few uncommon words or a longer phrase.")
            )
