#include "facecast/net/auth.h"

#include <gtest/gtest.h>

namespace facecast::net {
namespace {

constexpr char kSecret[] = "0123456789abcdef0123";

TEST(Base64Url, MatchesRfc4648Vectors) {
  // RFC 4648 §10 vectors, without padding, and the url alphabet.
  EXPECT_EQ(Base64UrlEncode(""), "");
  EXPECT_EQ(Base64UrlEncode("f"), "Zg");
  EXPECT_EQ(Base64UrlEncode("fo"), "Zm8");
  EXPECT_EQ(Base64UrlEncode("foo"), "Zm9v");
  EXPECT_EQ(Base64UrlEncode("foob"), "Zm9vYg");
  EXPECT_EQ(Base64UrlEncode("fooba"), "Zm9vYmE");
  EXPECT_EQ(Base64UrlEncode("foobar"), "Zm9vYmFy");
  EXPECT_EQ(Base64UrlEncode("\xfb\xff"), "-_8");
  std::string out;
  ASSERT_TRUE(Base64UrlDecode("Zm9vYmFy", &out));
  EXPECT_EQ(out, "foobar");
  ASSERT_TRUE(Base64UrlDecode("-_8", &out));
  EXPECT_EQ(out, "\xfb\xff");
  EXPECT_FALSE(Base64UrlDecode("Zm9v=", &out));  // padding
  EXPECT_FALSE(Base64UrlDecode("Zm+v", &out));   // standard alphabet
  EXPECT_FALSE(Base64UrlDecode("Z", &out));      // impossible length
  EXPECT_FALSE(Base64UrlDecode("Zh", &out));     // non-zero trailing bits
}

TEST(Token, RoundTrips) {
  TokenClaims claims{"room-1", proto::ROLE_PUBLISH, 2000000000};
  Result<std::string> token = MintToken(claims, kSecret);
  ASSERT_TRUE(token.ok()) << token.status().message();
  const std::string payload = token->substr(0, token->find('.'));
  std::string decoded;
  ASSERT_TRUE(Base64UrlDecode(payload, &decoded));
  EXPECT_EQ(decoded, "room-1|publish|2000000000");
  TokenCheck check = VerifyToken(*token, kSecret, 1999999999);
  ASSERT_TRUE(check.ok()) << check.message;
  EXPECT_EQ(check.claims.room, "room-1");
  EXPECT_EQ(check.claims.role, proto::ROLE_PUBLISH);
  EXPECT_EQ(check.claims.expiry_unix, 2000000000);
  EXPECT_TRUE(VerifyToken(*token, kSecret, 2000000000).ok());  // expiry second is valid
}

TEST(Token, SignatureIsHmacSha256OfThePayload) {
  // Vector from the OpenSSL command line:
  //   printf 'r|subscribe|1' | openssl dgst -sha256 -hmac 0123456789abcdef0123 -binary |
  //     basenc --base64url
  Result<std::string> token = MintToken({"r", proto::ROLE_SUBSCRIBE, 1}, kSecret);
  ASSERT_TRUE(token.ok());
  EXPECT_EQ(*token, "cnxzdWJzY3JpYmV8MQ.oKRfPtGk_mFjc-M3_nS_qpeVn9a_obCVl1CeWzyDd4Q");
}

TEST(Token, RefusesForgedExpiredAndMalformed) {
  TokenClaims claims{"room", proto::ROLE_SUBSCRIBE, 1000};
  const std::string token = *MintToken(claims, kSecret);
  EXPECT_EQ(VerifyToken(token, kSecret, 1001).error, TokenError::kExpired);
  EXPECT_NE(VerifyToken(token, kSecret, 1001).message.find("expired"), std::string::npos);
  EXPECT_EQ(VerifyToken(token, "another-secret-of-length", 0).error, TokenError::kForged);
  EXPECT_EQ(VerifyToken("", kSecret, 0).error, TokenError::kMissing);
  EXPECT_EQ(VerifyToken("abc", kSecret, 0).error, TokenError::kMalformed);
  EXPECT_EQ(VerifyToken("a.b.c", kSecret, 0).error, TokenError::kMalformed);
  EXPECT_EQ(VerifyToken(std::string(2000, 'a') + ".b", kSecret, 0).error, TokenError::kMalformed);
  // Any change of the payload breaks the signature.
  std::string altered =
      Base64UrlEncode("room|subscribe|9999999999") + token.substr(token.find('.'));
  EXPECT_EQ(VerifyToken(altered, kSecret, 0).error, TokenError::kForged);
  for (size_t i = 0; i < token.size(); ++i) {
    std::string t = token;
    t[i] = t[i] == 'A' ? 'B' : 'A';
    EXPECT_FALSE(VerifyToken(t, kSecret, 0).ok()) << "flipped byte " << i;
  }
}

TEST(Token, MintValidatesItsInput) {
  EXPECT_FALSE(MintToken({"room", proto::ROLE_PUBLISH, 1}, "short").ok());
  EXPECT_FALSE(MintToken({"bad|room", proto::ROLE_PUBLISH, 1}, kSecret).ok());
  EXPECT_FALSE(MintToken({"", proto::ROLE_PUBLISH, 1}, kSecret).ok());
  EXPECT_FALSE(MintToken({"room", proto::ROLE_UNSPECIFIED, 1}, kSecret).ok());
  EXPECT_FALSE(MintToken({std::string(200, 'a'), proto::ROLE_PUBLISH, 1}, kSecret).ok());
}

TEST(Roles, ParseAndName) {
  EXPECT_EQ(*ParseRole("publish"), proto::ROLE_PUBLISH);
  EXPECT_EQ(*ParseRole("subscribe"), proto::ROLE_SUBSCRIBE);
  EXPECT_FALSE(ParseRole("admin").ok());
  EXPECT_EQ(RoleName(proto::ROLE_SUBSCRIBE), "subscribe");
}

}  // namespace
}  // namespace facecast::net
