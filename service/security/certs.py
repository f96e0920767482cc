"""A plant CA and one key, certificate and password per identity.

A credentials directory holds, for a CA and identities ``NAME``:

================  ==================================================================  ======
file              what                                                                mode
================  ==================================================================  ======
``ca.pem``        the plant CA's certificate (every process trusts it)                0644
``ca.key``        the CA's private key (keep it off the plant: it issues identities)  0600
``NAME.pem``      the identity's certificate, signed by the CA, CN = NAME             0644
``NAME.key``      its private key (PKCS#8, EC P-256)                                  0600
``NAME.password`` its Zenoh password (random, 32 URL-safe characters)                 0600
================  ==================================================================  ======

Certificates carry both TLS usages (server and client), so one identity may listen and
connect, and subject alternative names for the hosts it is reached at (default
``localhost`` and ``127.0.0.1``). Issuing again into the same directory reuses the CA and the
existing passwords, and replaces the named certificates (rotation, ``docs/deploy.md``).

The directory must be the user's alone (mode 0700, not a symbolic link): one that others may
read or write is refused, since they could read the keys or plant a file or link where a key
is about to be written. Every file is written to a temporary file created exclusively
(``O_CREAT | O_EXCL | O_NOFOLLOW``) with its final mode, relative to the opened directory, then
renamed over the old one.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import logging
import os
import re
import secrets
import stat
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from schemas.ids import MAX_ID_LENGTH, PART_ID_CHARS

log = logging.getLogger(__name__)

#: Identity names: also Zenoh user names, certificate common names and file names, so part
#: ids (:mod:`schemas.ids`) that start with a letter or digit.
NAME_RE = re.compile(rf"^[A-Za-z0-9][{PART_ID_CHARS}]{{0,{MAX_ID_LENGTH - 1}}}$")
#: Hosts written into a certificate when none are given.
DEFAULT_HOSTS: tuple[str, ...] = ("localhost", "127.0.0.1")
#: Validity of issued certificates and of the CA (days).
DEFAULT_DAYS = 825
CA_DAYS = 3650
CA_COMMON_NAME = "clearmon plant CA"
#: Characters of entropy source for a password: ``secrets.token_urlsafe(24)`` -> 32 chars.
PASSWORD_BYTES = 24


class CredentialsError(ValueError):
    """A credentials directory or a name that cannot be used."""


@dataclass(frozen=True)
class IdentityFiles:
    """Paths of one identity's credentials in a credentials directory.

    Attributes
    ----------
    name : str
        The identity (certificate common name and Zenoh user name).
    ca, certificate, key, password : pathlib.Path
        ``ca.pem``, ``NAME.pem``, ``NAME.key`` and ``NAME.password``.
    """

    name: str
    ca: Path
    certificate: Path
    key: Path
    password: Path

    def read_password(self) -> str:
        """The identity's password (the file's first line).

        Raises
        ------
        CredentialsError
            If the file is missing or empty.
        """
        try:
            text = self.password.read_text(encoding="utf-8").strip()
        except OSError as exc:
            raise CredentialsError(f"{self.password}: cannot read password: {exc}") from None
        if not text or ":" in text or "\n" in text:
            raise CredentialsError(f"{self.password}: password must be one line without ':'")
        return text


def check_name(name: str) -> str:
    """Return ``name`` if it is a valid identity name, else raise :class:`CredentialsError`."""
    if not NAME_RE.fullmatch(name):
        raise CredentialsError(
            f"identity name {name!r} must be 1-{MAX_ID_LENGTH} characters of [{PART_ID_CHARS}], "
            "starting with a letter or digit"
        )
    return name


def identity_files(directory: str | Path, name: str) -> IdentityFiles:
    """Paths of ``name``'s credentials in ``directory`` (not checked for existence)."""
    d = Path(directory)
    check_name(name)
    return IdentityFiles(
        name=name,
        ca=d / "ca.pem",
        certificate=d / f"{name}.pem",
        key=d / f"{name}.key",
        password=d / f"{name}.password",
    )


def _open_directory(d: Path) -> int:
    """Open (creating it 0700 if missing) a credentials directory that only its owner reaches.

    Returns a file descriptor of the directory: every file is then created relative to it, so
    the checked directory is the one written, even if its path is swapped meanwhile.

    Raises
    ------
    CredentialsError
        If ``d`` is a symbolic link or not a directory, belongs to another user, or has any
        group or other permission bit (others could read the keys or plant files).
    """
    rule = "a credentials directory must be a directory of yours with mode 0700"
    try:
        d.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.mkdir(d, 0o700)
            log.info("created the credentials directory %s (mode 0700)", d)
        except FileExistsError:
            pass
        fd = os.open(d, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except OSError as exc:
        if os.path.islink(d):
            raise CredentialsError(
                f"{d}: is a symbolic link: refused ({rule}, not a link)"
            ) from None
        raise CredentialsError(
            f"{d}: cannot open the credentials directory ({rule}): {exc}"
        ) from None
    st = os.fstat(fd)
    problem = None
    if st.st_uid != os.geteuid():
        problem = f"belongs to uid {st.st_uid}, not to this user (uid {os.geteuid()})"
    elif stat.S_IMODE(st.st_mode) & 0o077:
        problem = (
            f"has mode {stat.S_IMODE(st.st_mode):04o}: group or others may read or write it "
            f"(chmod 700 {d}, after checking nobody else planted files in it)"
        )
    if problem is not None:
        os.close(fd)
        raise CredentialsError(f"{d}: {problem}: refused ({rule})")
    return fd


def _write(directory_fd: int, path: Path, data: bytes, mode: int) -> None:
    """Write ``data`` to ``path`` (a file of the open directory) with permissions ``mode`` from
    the start: a temporary file created exclusively, never through a link, then renamed.

    A ``NAME.tmp`` already there (a crash, or a planted file or link) is removed (the link,
    never its target) and the temporary file created anew.
    """
    name, tmp = path.name, path.name + ".tmp"
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
    try:
        fd = os.open(tmp, flags, mode, dir_fd=directory_fd)
    except FileExistsError:
        log.warning(
            "%s: removing a stale temporary file (not followed if a link)", path.parent / tmp
        )
        os.unlink(tmp, dir_fd=directory_fd)
        fd = os.open(tmp, flags, mode, dir_fd=directory_fd)
    try:
        os.fchmod(fd, mode)  # the umask may have removed bits; never added any
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view) :]
        os.fsync(fd)
    except BaseException:
        os.close(fd)
        os.unlink(tmp, dir_fd=directory_fd)
        raise
    os.close(fd)
    os.replace(tmp, name, src_dir_fd=directory_fd, dst_dir_fd=directory_fd)


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )


def _san(hosts: Sequence[str]) -> x509.SubjectAlternativeName:
    names: list[x509.GeneralName] = []
    for h in hosts:
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            if not re.fullmatch(r"[A-Za-z0-9*]([A-Za-z0-9.-]*[A-Za-z0-9])?", h):
                raise CredentialsError(
                    f"host {h!r} is neither an IP address nor a DNS name"
                ) from None
            names.append(x509.DNSName(h))
    return x509.SubjectAlternativeName(names)


def issue_ca(
    common_name: str = CA_COMMON_NAME, *, days: int = CA_DAYS
) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """A new self-signed CA (EC P-256) that may sign end-entity certificates only.

    Parameters
    ----------
    common_name : str
        Subject common name of the CA.
    days : int
        Validity (days from now; backdated by 5 minutes for clock skew).

    Returns
    -------
    key : EllipticCurvePrivateKey
    certificate : cryptography.x509.Certificate
    """
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)])
    now = dt.datetime.now(dt.UTC)
    ski = x509.SubjectKeyIdentifier.from_public_key(key.public_key())
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=False,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=True,
                crl_sign=True,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(ski, critical=False)
        .sign(key, hashes.SHA256())
    )
    return key, cert


def issue_certificate(
    ca_key: ec.EllipticCurvePrivateKey,
    ca_cert: x509.Certificate,
    name: str,
    hosts: Sequence[str] = DEFAULT_HOSTS,
    *,
    days: int = DEFAULT_DAYS,
) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """An identity's key and certificate, signed by the CA.

    Parameters
    ----------
    ca_key, ca_cert
        The issuing CA (:func:`issue_ca` or :func:`load_ca`).
    name : str
        Common name (the identity; Zenoh's ACL matches it as ``cert_common_names``).
    hosts : sequence of str
        DNS names and IP addresses the identity is reached at (subject alternative names).
    days : int
        Validity in days.

    Returns
    -------
    key : EllipticCurvePrivateKey
    certificate : cryptography.x509.Certificate

    Raises
    ------
    CredentialsError
        For an invalid name or host, or no host.
    """
    check_name(name)
    if not hosts:
        raise CredentialsError(f"certificate of {name!r} needs at least one host")
    key = ec.generate_private_key(ec.SECP256R1())
    now = dt.datetime.now(dt.UTC)
    ca_ski = ca_cert.extensions.get_extension_for_class(x509.SubjectKeyIdentifier).value
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)]))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=False,
                crl_sign=False,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .add_extension(
            x509.ExtendedKeyUsage(
                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
            ),
            critical=False,
        )
        .add_extension(_san(hosts), critical=False)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_subject_key_identifier(ca_ski), critical=False
        )
        .sign(ca_key, hashes.SHA256())
    )
    return key, cert


def load_ca(directory: str | Path) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    """The CA of a credentials directory (``ca.key`` and ``ca.pem``).

    Raises
    ------
    CredentialsError
        If either file is missing or unreadable.
    """
    d = Path(directory)
    try:
        key = serialization.load_pem_private_key((d / "ca.key").read_bytes(), password=None)
        cert = x509.load_pem_x509_certificate((d / "ca.pem").read_bytes())
    except (OSError, ValueError) as exc:
        raise CredentialsError(f"{d}: cannot load the CA (ca.key, ca.pem): {exc}") from None
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise CredentialsError(f"{d / 'ca.key'}: expected an EC private key")
    return key, cert


def write_credentials(
    directory: str | Path,
    names: Sequence[str],
    hosts: Sequence[str] = DEFAULT_HOSTS,
    *,
    days: int = DEFAULT_DAYS,
) -> dict[str, IdentityFiles]:
    """Issue the CA (unless the directory has one) and each name's key, certificate, password.

    Parameters
    ----------
    directory : str or Path
        Credentials directory: created with mode 0700 if missing; an existing one must be a
        directory (not a symbolic link) of this user with no group or other permission bit.
    names : sequence of str
        Identities to issue; their certificates are replaced if present, their passwords kept.
    hosts : sequence of str
        Subject alternative names of every certificate issued now.
    days : int
        Validity of the certificates issued now.

    Returns
    -------
    dict
        ``name -> IdentityFiles``.

    Raises
    ------
    CredentialsError
        No names, a duplicate or invalid name, an invalid host, a broken CA in the directory,
        or a directory that others may reach (a link, another owner, group or other bits).
    """
    if not names:
        raise CredentialsError("give at least one identity name")
    if len(set(names)) != len(names):
        raise CredentialsError(f"duplicate identity names in {list(names)}")
    for n in names:
        check_name(n)
    _san(hosts)  # validate before writing anything
    d = Path(directory)
    dfd = _open_directory(d)
    try:
        if (d / "ca.key").exists() or (d / "ca.pem").exists():
            ca_key, ca_cert = load_ca(d)
            log.info("reusing the CA of %s", d)
        else:
            ca_key, ca_cert = issue_ca()
            _write(dfd, d / "ca.key", _key_pem(ca_key), 0o600)
            _write(dfd, d / "ca.pem", ca_cert.public_bytes(serialization.Encoding.PEM), 0o644)
            log.info("new CA in %s", d)
        out = {}
        for n in names:
            files = identity_files(d, n)
            key, cert = issue_certificate(ca_key, ca_cert, n, hosts, days=days)
            _write(dfd, files.key, _key_pem(key), 0o600)
            _write(dfd, files.certificate, cert.public_bytes(serialization.Encoding.PEM), 0o644)
            if not files.password.exists():
                password = (secrets.token_urlsafe(PASSWORD_BYTES) + "\n").encode()
                _write(dfd, files.password, password, 0o600)
            out[n] = files
    finally:
        os.close(dfd)
    return out
