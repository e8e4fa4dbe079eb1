"""
Fast DDS profile text for TCPv4 with TLS: the encrypted link the ros-jazzy wheels can make.

The Fast DDS of the wheels has no DDS Security, but its TCP transport has TLS. One host listens
(``handshake_role`` SERVER, a listening port), the others connect to it (CLIENT, an initial peer
on it); every side presents a certificate signed by the rig's CA and verifies the other's
(VERIFY_PEER + VERIFY_FAIL_IF_NO_PEER_CERT), the builtin UDP and shared-memory transports off,
so nothing goes out unencrypted. Give the file to a process with
``FASTRTPS_DEFAULT_PROFILES_FILE``. See ``doc/secure_links.md``.

The initial peer's *logical* port is what a TCP locator needs besides the physical one: it is
the server participant's metatraffic unicast port of the RTPS port mapping,
``7400 + 250 * domain + 10 + 2 * participant_id``; with the listening port in its place no
participant is ever discovered (that, not TLS, stopped the first try here).
"""

from dataclasses import dataclass
from xml.sax.saxutils import escape


def metatraffic_unicast_port(domain_id, participant_id=0):
    """Return the RTPS logical port of a participant's discovery traffic (the port mapping)."""
    return 7400 + 250 * int(domain_id) + 10 + 2 * int(participant_id)


@dataclass(frozen=True)
class TlsFiles:
    """The PEM files of one host: its private key, its certificate and the CA to verify with."""

    private_key: str
    certificate: str
    ca_certificate: str


def tls_tcp_profile(files, role, listening_port=None, server=None):
    """
    Return the XML of a default participant profile with a TLS TCPv4 transport only.

    Parameters
    ----------
    files : TlsFiles
        Absolute paths of the PEM files.
    role : str
        ``'SERVER'`` (listens on ``listening_port``) or ``'CLIENT'`` (connects to ``server``).
    listening_port : int, optional
        TCP port the server listens on.
    server : tuple, optional
        ``(address, physical port, logical port)`` of the server, for a client: the logical
        port from :func:`metatraffic_unicast_port`.

    """
    if role not in ('SERVER', 'CLIENT'):
        raise ValueError(f"role = {role!r} must be 'SERVER' or 'CLIENT'")
    listen = (f'<listening_ports><port>{int(listening_port)}</port></listening_ports>'
              if listening_port is not None else '')
    peers = ''
    if server is not None:
        address, physical, logical = server
        peers = (f'<initialPeersList><locator><tcpv4><address>{escape(address)}</address>'
                 f'<physical_port>{int(physical)}</physical_port><port>{int(logical)}</port>'
                 '</tcpv4></locator></initialPeersList>')
    verify = ''.join(f'<verify>{mode}</verify>'
                     for mode in ('VERIFY_PEER', 'VERIFY_FAIL_IF_NO_PEER_CERT'))
    options = ''.join(f'<option>{option}</option>' for option in (
        'DEFAULT_WORKAROUNDS', 'NO_COMPRESSION', 'NO_SSLV2', 'NO_SSLV3'))
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
 <profiles>
  <transport_descriptors>
   <transport_descriptor>
    <transport_id>vt_tls_tcp</transport_id>
    <type>TCPv4</type>
    {listen}
    <tls>
     <private_key_file>{escape(files.private_key)}</private_key_file>
     <cert_chain_file>{escape(files.certificate)}</cert_chain_file>
     <verify_file>{escape(files.ca_certificate)}</verify_file>
     <verify_mode>{verify}</verify_mode>
     <options>{options}</options>
     <handshake_role>{role}</handshake_role>
    </tls>
   </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="vt_tls_participant" is_default_profile="true">
   <rtps>
    <userTransports><transport_id>vt_tls_tcp</transport_id></userTransports>
    <useBuiltinTransports>false</useBuiltinTransports>
    <builtin>{peers}</builtin>
   </rtps>
  </participant>
 </profiles>
</dds>
"""
