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

Several processes per host: a discovery server over the same TLS transport
(:func:`discovery_server_profile`, :func:`discovery_client_profile`), which relays the
locators; :mod:`vt_dynamics.ros.secure_setup` makes the certificates and the files.
"""

from dataclasses import dataclass
from xml.sax.saxutils import escape

#: GUID prefix of the discovery server (Fast DDS's usual one for server id 0): the clients
#: name the server they trust by it.
DISCOVERY_SERVER_PREFIX = '44.53.00.5f.45.50.52.4f.53.49.4d.41'


#: What Fast DDS 2.14.5 prints when a plain-TCP participant aborts at its exit after a TLS peer
#: refused it (asio's ``local_endpoint`` on a socket already closed; SIGABRT). Seen once in
#: three runs of ``test/system/test_tls_link.py``, only in the stranger's process.
PLAIN_CLIENT_ABORT = 'local_endpoint: Bad file descriptor'


def stranger_exited(returncode, log):
    """Tell whether a refused participant ended as it may: 0, or that abort at its exit."""
    return returncode == 0 or (returncode == -6 and PLAIN_CLIENT_ABORT in log)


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

    Simple discovery: one link between two processes (see :func:`discovery_server_profile`
    for several processes per host).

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
    builtin = ''
    if server is not None:
        builtin = f'<initialPeersList>{_tcp_locator(*server)}</initialPeersList>'
    return _document(_transport(files, role, listening_port), '', builtin)


def discovery_server_profile(files, address, port):
    """
    Return the XML of the discovery SERVER participant: TLS TCPv4, listening on ``port``.

    The server relays every client's locators to the others (simple discovery over TCP does
    not, so processes that only know one peer never meet): each client then opens its own
    TLS connection to each other one for the data. Its GUID prefix is
    :data:`DISCOVERY_SERVER_PREFIX`; ``address`` is the one the clients reach it at.
    """
    builtin = ('<discovery_config><discoveryProtocol>SERVER</discoveryProtocol>'
               '</discovery_config><metatrafficUnicastLocatorList>'
               f'{_tcp_locator(address, port, port)}</metatrafficUnicastLocatorList>')
    return _document(_transport(files, 'DEFAULT', port),
                     f'<prefix>{DISCOVERY_SERVER_PREFIX}</prefix>', builtin)


def discovery_client_profile(files, server_address, server_port, listening_port=0):
    """
    Return the XML of a CLIENT of the discovery server at ``server_address:server_port``.

    ``listening_port`` 0 lets each process take a free TCP port, so every process of a host
    can share one profile; the other clients reach it there (the server tells them).
    ``handshake_role`` DEFAULT: a client both connects (TLS client) and accepts (TLS server).
    """
    builtin = ('<discovery_config><discoveryProtocol>CLIENT</discoveryProtocol>'
               f'<discoveryServersList><RemoteServer prefix="{DISCOVERY_SERVER_PREFIX}">'
               '<metatrafficUnicastLocatorList>'
               f'{_tcp_locator(server_address, server_port, server_port)}'
               '</metatrafficUnicastLocatorList></RemoteServer></discoveryServersList>'
               '</discovery_config>')
    return _document(_transport(files, 'DEFAULT', listening_port), '', builtin)


def _tcp_locator(address, physical_port, logical_port):
    return (f'<locator><tcpv4><address>{escape(str(address))}</address>'
            f'<physical_port>{int(physical_port)}</physical_port>'
            f'<port>{int(logical_port)}</port></tcpv4></locator>')


def _transport(files, role, listening_port):
    """Return the TLS TCPv4 transport descriptor: mutual verification against the rig's CA."""
    listen = (f'<listening_ports><port>{int(listening_port)}</port></listening_ports>'
              if listening_port is not None else '')
    verify = ''.join(f'<verify>{mode}</verify>'
                     for mode in ('VERIFY_PEER', 'VERIFY_FAIL_IF_NO_PEER_CERT'))
    options = ''.join(f'<option>{option}</option>' for option in (
        'DEFAULT_WORKAROUNDS', 'NO_COMPRESSION', 'NO_SSLV2', 'NO_SSLV3'))
    return f"""<transport_descriptor>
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
   </transport_descriptor>"""


def _document(transport, rtps_head, builtin):
    """Return the profiles file: the transport, and the default participant using only it."""
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
 <profiles>
  <transport_descriptors>
   {transport}
  </transport_descriptors>
  <participant profile_name="vt_tls_participant" is_default_profile="true">
   <rtps>
    {rtps_head}
    <userTransports><transport_id>vt_tls_tcp</transport_id></userTransports>
    <useBuiltinTransports>false</useBuiltinTransports>
    <builtin>{builtin}</builtin>
   </rtps>
  </participant>
 </profiles>
</dds>
"""
